//! The counters and health of one link, as its task publishes them.

/// Counters and health of one link, published on a `watch` channel.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct LinkStatus {
    pub url: String,
    /// Transport open (for UDP: socket bound).
    pub open: bool,
    pub frames_in: u64,
    pub frames_out: u64,
    pub rejected_crc: u64,
    pub rejected_decode: u64,
    pub rejected_unsigned: u64,
    pub rejected_bad_signature: u64,
    /// Frames claiming system id 0 (the broadcast address is never a sender).
    pub rejected_sysid: u64,
    /// Bytes that belong to no frame (garbage, damaged frames), skipped.
    pub garbage_bytes: u64,
    /// Well-formed frames of message ids the common dialect does not know (ArduPilot's
    /// own messages, say), skipped whole.
    pub unknown_messages: u64,
    /// Frames decoded with enum values the dialect does not know (kept as numbers).
    pub lenient_decodes: u64,
    /// Times resynchronising on garbage used up its checksum budget (the rest of the
    /// datagram, or of the stream's burst, was skipped unchecked).
    pub resync_budget_exhausted: u64,
    /// Datagrams longer than the link's `max_datagram`, dropped unparsed.
    pub oversize_datagrams: u64,
    /// Times a system id was heard from a second address while its first was alive.
    pub identity_conflicts: u64,
    /// Frames claiming a known system id from an address that is not its own (dropped).
    pub foreign_frames: u64,
    /// UDP: datagrams the OS dropped because the receive buffer was full, over every
    /// socket of this link (Linux: `/proc/net/udp`); `None` where the OS does not say.
    pub kernel_drops: Option<u64>,
    /// UDP: the receive buffer the OS granted, as it reports it (Linux: twice the size
    /// asked for).
    pub recv_buffer_bytes: Option<u64>,
    /// Frames for a vehicle whose queue was full (dropped, never blocking the link).
    pub dropped_overflow: u64,
    /// Frames we could not send (e.g. no address known for the target system).
    pub unroutable: u64,
    pub reopens: u64,
    pub last_error: Option<String>,
}
