#!/usr/bin/env python3
"""One SITL stub aircraft: `python sitl/stub.py --mission FILE --uav ID --gcs udp:127.0.0.1:14550`."""

import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from rendezvous_sitl.cli import main  # noqa: E402

if __name__ == "__main__":
    sys.exit(main())
