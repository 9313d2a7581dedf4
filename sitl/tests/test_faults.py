"""Fault injection on the link: drop / duplicate / delay, seeded."""

from rendezvous_sitl.link import FaultInjector, Faults, Link, Transport


def test_drop_probability_roughly_honoured():
    for p in (0.05, 0.2, 0.5):
        inj = FaultInjector(Faults(drop=p), seed=1)
        n = 20000
        lost = sum(1 for _ in range(n) if not inj.fate("out", 0.0))
        assert abs(lost / n - p) < 0.015, (p, lost / n)
        assert inj.stats["out"][:2] == [n, lost]


def test_dup_and_seed_reproducible():
    a = [FaultInjector(Faults(drop=0.1, dup=0.3), seed=42).fate("in", 0.0) for _ in range(1)]
    inj1 = FaultInjector(Faults(drop=0.1, dup=0.3), seed=42)
    inj2 = FaultInjector(Faults(drop=0.1, dup=0.3), seed=42)
    f1 = [len(inj1.fate("in", 0.0)) for _ in range(5000)]
    f2 = [len(inj2.fate("in", 0.0)) for _ in range(5000)]
    assert f1 == f2 and a
    dup_rate = f1.count(2) / 5000
    assert abs(dup_rate - 0.9 * 0.3) < 0.03


def test_direction_filter():
    inj = FaultInjector(Faults(drop=1.0, direction="in"), seed=0)
    assert inj.fate("out", 5.0) == [5.0]
    assert inj.fate("in", 5.0) == []


class FakeTransport(Transport):
    def __init__(self):
        self.sent, self.inbox = [], []

    def send_raw(self, data):
        self.sent.append(data)

    def recv_raw(self):
        out, self.inbox = self.inbox, []
        return out

    def fileno(self):
        return -1


def test_link_delay_and_drop_both_directions():
    t = FakeTransport()
    link = Link(t, Faults(delay_ms=100.0), seed=3)
    link.send(b"a", 1000.0)
    assert t.sent == [] and link.next_deadline() == 1100.0
    t.inbox.append(b"x")
    assert link.poll(1050.0) == []  # received now, delivered 100 ms later
    assert link.poll(1100.0) == [] and t.sent == [b"a"]
    assert link.poll(1150.0) == [b"x"]
    t2 = FakeTransport()
    link2 = Link(t2, Faults(drop=0.3), seed=9)
    for i in range(2000):
        link2.send(b"p", float(i))
        t2.inbox.append(b"q")
    got = link2.poll(3000.0)
    assert abs(len(t2.sent) / 2000 - 0.7) < 0.04 and abs(len(got) / 2000 - 0.7) < 0.04
