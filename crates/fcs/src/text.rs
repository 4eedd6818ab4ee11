//! Fixed-capacity text for status messages, so that per-step code never allocates.

use std::fmt;

/// Capacity of a [`Text`] in bytes: the `text` field of MAVLink `STATUSTEXT` (50 chars).
pub const TEXT_CAPACITY: usize = 50;

/// A UTF-8 string of at most [`TEXT_CAPACITY`] bytes, stored inline. Writing past the capacity
/// truncates at a character boundary (never panics).
#[derive(Clone, Copy, PartialEq, Eq)]
pub struct Text {
    buf: [u8; TEXT_CAPACITY],
    len: u8,
}

impl Text {
    /// The empty text.
    pub const fn new() -> Self {
        Self {
            buf: [0; TEXT_CAPACITY],
            len: 0,
        }
    }

    /// A text from `s`, truncated to [`TEXT_CAPACITY`] bytes at a character boundary.
    pub fn from_str_truncated(s: &str) -> Self {
        let mut t = Self::new();
        t.push_str(s);
        t
    }

    /// Formats `args` into a new text, truncating (e.g. `Text::format(format_args!(..))`).
    pub fn format(args: fmt::Arguments<'_>) -> Self {
        let mut t = Self::new();
        // Our `write_str` never fails; truncation is silent by design.
        let _ = fmt::Write::write_fmt(&mut t, args);
        t
    }

    /// The text.
    pub fn as_str(&self) -> &str {
        // Only whole UTF-8 characters are ever copied in, so this cannot fail; fall back to
        // an empty string rather than panic.
        std::str::from_utf8(&self.buf[..self.len as usize]).unwrap_or("")
    }

    /// The bytes, for a MAVLink `char\[50\]` field (unused bytes are zero).
    pub fn as_bytes_padded(&self) -> &[u8; TEXT_CAPACITY] {
        &self.buf
    }

    /// Length in bytes.
    pub fn len(&self) -> usize {
        self.len as usize
    }

    /// True when empty.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    fn push_str(&mut self, s: &str) {
        for c in s.chars() {
            let n = c.len_utf8();
            let at = self.len as usize;
            if at + n > TEXT_CAPACITY {
                return;
            }
            c.encode_utf8(&mut self.buf[at..at + n]);
            self.len += n as u8;
        }
    }
}

impl Default for Text {
    fn default() -> Self {
        Self::new()
    }
}

impl fmt::Write for Text {
    fn write_str(&mut self, s: &str) -> fmt::Result {
        self.push_str(s);
        Ok(())
    }
}

impl fmt::Display for Text {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl fmt::Debug for Text {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        fmt::Debug::fmt(self.as_str(), f)
    }
}

/// MAVLink `MAV_SEVERITY` of a status message.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Severity {
    /// System is unusable (0).
    Emergency = 0,
    /// Action must be taken immediately (1).
    Alert = 1,
    /// Critical conditions (2).
    Critical = 2,
    /// Error conditions (3).
    Error = 3,
    /// Warning conditions (4).
    Warning = 4,
    /// Normal but significant (5).
    Notice = 5,
    /// Informational (6).
    Info = 6,
    /// Debug-level (7).
    Debug = 7,
}

impl Severity {
    /// The `MAV_SEVERITY` value.
    pub fn mav_severity(self) -> u8 {
        self as u8
    }
}

/// A status message to send as `STATUSTEXT` (and to log).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Notice {
    /// Autopilot-clock time at which it was raised \[s\].
    pub time_s: f64,
    /// Severity.
    pub severity: Severity,
    /// The message, ≤ 50 bytes.
    pub text: Text,
}

/// Capacity of a [`NoticeQueue`].
pub const NOTICE_CAPACITY: usize = 16;

/// A fixed-capacity FIFO of notices: pushing into a full queue drops the oldest and counts it.
#[derive(Debug, Clone, Copy)]
pub struct NoticeQueue {
    items: [Option<Notice>; NOTICE_CAPACITY],
    head: usize,
    len: usize,
    dropped: u64,
}

impl NoticeQueue {
    /// An empty queue.
    pub const fn new() -> Self {
        Self {
            items: [None; NOTICE_CAPACITY],
            head: 0,
            len: 0,
            dropped: 0,
        }
    }

    /// Appends a notice; when full, the oldest one is dropped (and counted).
    pub fn push(&mut self, n: Notice) {
        if self.len == NOTICE_CAPACITY {
            self.head = (self.head + 1) % NOTICE_CAPACITY;
            self.len -= 1;
            self.dropped += 1;
        }
        let at = (self.head + self.len) % NOTICE_CAPACITY;
        self.items[at] = Some(n);
        self.len += 1;
    }

    /// Removes and returns the oldest notice.
    pub fn pop(&mut self) -> Option<Notice> {
        if self.len == 0 {
            return None;
        }
        let n = self.items[self.head].take();
        self.head = (self.head + 1) % NOTICE_CAPACITY;
        self.len -= 1;
        n
    }

    /// Number of queued notices.
    pub fn len(&self) -> usize {
        self.len
    }

    /// True when empty.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Notices dropped because the queue was full.
    pub fn dropped(&self) -> u64 {
        self.dropped
    }
}

impl Default for NoticeQueue {
    fn default() -> Self {
        Self::new()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn text_truncates_at_capacity_on_char_boundary() {
        let long = "é".repeat(40); // 80 bytes
        let t = Text::from_str_truncated(&long);
        assert_eq!(t.len(), 50);
        assert_eq!(t.as_str().chars().count(), 25);
        let f = Text::format(format_args!("motor {}: thrust loss {:.0} %", 2, 30.4));
        assert_eq!(f.as_str(), "motor 2: thrust loss 30 %");
    }

    #[test]
    fn queue_drops_oldest_when_full() {
        let mut q = NoticeQueue::new();
        for i in 0..(NOTICE_CAPACITY + 3) {
            q.push(Notice {
                time_s: i as f64,
                severity: Severity::Info,
                text: Text::format(format_args!("{i}")),
            });
        }
        assert_eq!(q.len(), NOTICE_CAPACITY);
        assert_eq!(q.dropped(), 3);
        assert_eq!(q.pop().unwrap().text.as_str(), "3");
    }
}
