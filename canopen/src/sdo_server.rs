//! The SDO server (CiA 301 §7.2.4.3): expedited transfers with and without
//! size indication, segmented upload and download, over any
//! [`ObjectStore`] (the drive's object dictionary, [`crate::drive`], or a
//! test's).
//!
//! Sans-I/O and allocation-free: [`SdoServer::on_request`] takes a decoded
//! request and gives the response to send (or none),
//! [`SdoServer::on_malformed`] answers a frame that did not decode, and
//! [`SdoServer::poll`] aborts a transfer that has been idle for
//! [`SdoServer::timeout_us`] with `0x05040000`. A value travels through a
//! buffer of `N` bytes; a longer one is refused.
//!
//! The rules, each refusal an abort frame that ends the transfer:
//!
//! | situation | abort |
//! |---|---|
//! | a segment, or an upload segment request, with the wrong toggle bit | `0x05030000` |
//! | a segment request while no transfer is in progress; an initiate while one is; block transfer (`ccs` 5, 6), `ccs` 7, a frame that is not 8 bytes | `0x05040001` |
//! | no frame of the client for [`SdoServer::timeout_us`] during a transfer | `0x05040000` |
//! | more data than the size indicated, or than the buffer holds | `0x06070012` |
//! | the last segment leaves the data shorter than the size indicated | `0x06070013` |
//! | a value longer than the buffer (upload) | `0x08000000` |
//! | the store's own refusal (existence, access, type length `0x06070010`, range) | its code |
//!
//! An abort from the client ends the transfer without an answer. Bits that
//! CiA 301 marks as unused are ignored ([`crate::sdo`]).

use crate::sdo::{abort, ObjectAddress, SdoData, SdoRequest, SdoResponse, SdoSegment};

/// The objects an [`SdoServer`] reads and writes; every refusal is an SDO
/// abort code ([`abort`]).
pub trait ObjectStore {
    /// Copies the value of `a` into `buf` and gives its length. A value
    /// longer than `buf` is [`abort::GENERAL`].
    fn read(&self, a: ObjectAddress, buf: &mut [u8]) -> Result<usize, u32>;
    /// Whether a segmented download to `a` may begin: the object exists and
    /// is writable, and `size` (when the client indicated one) suits its
    /// type.
    fn check_write(&self, a: ObjectAddress, size: Option<u32>) -> Result<(), u32>;
    /// Writes `data` to `a`. `sized` is `false` for an expedited download
    /// without size indication (`0x22`): `data` is then 4 bytes and the
    /// store takes as many as the object's type has.
    fn write(&mut self, a: ObjectAddress, data: &[u8], sized: bool, now_us: u64)
        -> Result<(), u32>;
}

/// The server's default transfer timeout (µs): 1 s without a frame of the
/// client ends a segmented transfer.
pub const DEFAULT_TIMEOUT_US: u64 = 1_000_000;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum State {
    Idle,
    /// Segmented upload: `pos` bytes of `len` sent.
    Upload {
        a: ObjectAddress,
        toggle: bool,
        pos: usize,
        len: usize,
        last_us: u64,
    },
    /// Segmented download: `len` bytes received.
    Download {
        a: ObjectAddress,
        toggle: bool,
        size: Option<u32>,
        len: usize,
        last_us: u64,
    },
}

/// An SDO server with an `N`-byte transfer buffer.
#[derive(Debug, Clone)]
pub struct SdoServer<const N: usize> {
    state: State,
    buf: [u8; N],
    timeout_us: u64,
}

impl<const N: usize> Default for SdoServer<N> {
    fn default() -> Self {
        Self::new(DEFAULT_TIMEOUT_US)
    }
}

/// What a transfer in progress is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Transfer {
    /// A segmented upload of `len` bytes, `sent` of them sent.
    Upload {
        /// The object.
        address: ObjectAddress,
        /// Bytes sent.
        sent: usize,
        /// The value's length.
        len: usize,
    },
    /// A segmented download, `received` bytes so far.
    Download {
        /// The object.
        address: ObjectAddress,
        /// Bytes received.
        received: usize,
        /// The size the client indicated.
        size: Option<u32>,
    },
}

fn seg(b: &[u8]) -> SdoSegment {
    SdoSegment::new(&b[..b.len().min(7)]).unwrap_or(SdoSegment::EMPTY)
}

impl<const N: usize> SdoServer<N> {
    /// An idle server whose transfers time out after `timeout_us`.
    pub const fn new(timeout_us: u64) -> Self {
        SdoServer {
            state: State::Idle,
            buf: [0; N],
            timeout_us,
        }
    }

    /// The transfer timeout (µs).
    pub fn timeout_us(&self) -> u64 {
        self.timeout_us
    }

    /// The transfer in progress, if any.
    pub fn transfer(&self) -> Option<Transfer> {
        match self.state {
            State::Idle => None,
            State::Upload { a, pos, len, .. } => Some(Transfer::Upload {
                address: a,
                sent: pos,
                len,
            }),
            State::Download { a, len, size, .. } => Some(Transfer::Download {
                address: a,
                received: len,
                size,
            }),
        }
    }

    /// Drops a transfer in progress without an answer (NMT stop or reset:
    /// CiA 301 has no SDO in Stopped).
    pub fn reset(&mut self) {
        self.state = State::Idle;
    }

    fn current(&self) -> Option<ObjectAddress> {
        match self.state {
            State::Idle => None,
            State::Upload { a, .. } | State::Download { a, .. } => Some(a),
        }
    }

    /// Ends the transfer with abort `code` (at the transfer's object, or
    /// at `a` when none is in progress).
    fn abort(&mut self, a: ObjectAddress, code: u32) -> SdoResponse {
        let a = self.current().unwrap_or(a);
        self.state = State::Idle;
        SdoResponse::Abort(a, code)
    }

    /// The answer to a frame of the client that did not decode (wrong
    /// length, block transfer, `ccs` 7): abort `0x05040001` at the
    /// transfer's object, or at the address in bytes 1..3 of `data` (0:0
    /// when it is shorter), and the transfer ends.
    pub fn on_malformed(&mut self, data: &[u8]) -> SdoResponse {
        let a = if data.len() >= 4 {
            ObjectAddress::new(u16::from_le_bytes([data[1], data[2]]), data[3])
        } else {
            ObjectAddress::new(0, 0)
        };
        self.abort(a, abort::BAD_COMMAND)
    }

    /// Aborts a transfer idle for longer than the timeout: the abort frame
    /// (`0x05040000`) to send.
    pub fn poll(&mut self, now_us: u64) -> Option<SdoResponse> {
        let last = match self.state {
            State::Idle => return None,
            State::Upload { last_us, .. } | State::Download { last_us, .. } => last_us,
        };
        (now_us.saturating_sub(last) > self.timeout_us)
            .then(|| self.abort(ObjectAddress::new(0, 0), abort::TIMEOUT))
    }

    /// Handles one request; the response to send (none for an abort).
    pub fn on_request<S: ObjectStore + ?Sized>(
        &mut self,
        req: SdoRequest,
        store: &mut S,
        now_us: u64,
    ) -> Option<SdoResponse> {
        let none = ObjectAddress::new(0, 0);
        match (self.state, req) {
            (_, SdoRequest::Abort(..)) => {
                self.state = State::Idle;
                None
            }
            (State::Idle, SdoRequest::Upload(a)) => Some(self.initiate_upload(a, store, now_us)),
            (State::Idle, SdoRequest::Download(a, d)) => Some(
                match store.write(a, d.bytes(), d.size_indicated(), now_us) {
                    Ok(()) => SdoResponse::Download(a),
                    Err(code) => SdoResponse::Abort(a, code),
                },
            ),
            (State::Idle, SdoRequest::DownloadInit(a, size)) => {
                if let Err(code) = store.check_write(a, size) {
                    return Some(SdoResponse::Abort(a, code));
                }
                if size.is_some_and(|s| s as u64 > N as u64) {
                    return Some(SdoResponse::Abort(a, abort::LENGTH_TOO_HIGH));
                }
                self.state = State::Download {
                    a,
                    toggle: false,
                    size,
                    len: 0,
                    last_us: now_us,
                };
                Some(SdoResponse::Download(a))
            }
            (
                State::Upload {
                    a,
                    toggle,
                    pos,
                    len,
                    ..
                },
                SdoRequest::UploadSegment { toggle: t },
            ) => {
                if t != toggle {
                    return Some(self.abort(a, abort::TOGGLE));
                }
                let end = len.min(pos + 7);
                let data = seg(&self.buf[pos..end]);
                let last = end == len;
                self.state = if last {
                    State::Idle
                } else {
                    State::Upload {
                        a,
                        toggle: !toggle,
                        pos: end,
                        len,
                        last_us: now_us,
                    }
                };
                Some(SdoResponse::UploadSegment { toggle, last, data })
            }
            (
                State::Download {
                    a,
                    toggle,
                    size,
                    len,
                    ..
                },
                SdoRequest::DownloadSegment {
                    toggle: t,
                    last,
                    data,
                },
            ) => {
                if t != toggle {
                    return Some(self.abort(a, abort::TOGGLE));
                }
                let end = len + data.len();
                let limit = size.map_or(N as u64, |s| (s as u64).min(N as u64));
                if end as u64 > limit {
                    return Some(self.abort(a, abort::LENGTH_TOO_HIGH));
                }
                self.buf[len..end].copy_from_slice(data.bytes());
                if !last {
                    self.state = State::Download {
                        a,
                        toggle: !toggle,
                        size,
                        len: end,
                        last_us: now_us,
                    };
                    return Some(SdoResponse::DownloadSegment { toggle });
                }
                if size.is_some_and(|s| (end as u64) < s as u64) {
                    return Some(self.abort(a, abort::LENGTH_TOO_LOW));
                }
                self.state = State::Idle;
                Some(match store.write(a, &self.buf[..end], true, now_us) {
                    Ok(()) => SdoResponse::DownloadSegment { toggle },
                    Err(code) => SdoResponse::Abort(a, code),
                })
            }
            // A segment without a transfer, an initiate during one, a
            // segment of the other direction.
            (_, req) => Some(self.abort(req.address().unwrap_or(none), abort::BAD_COMMAND)),
        }
    }

    fn initiate_upload<S: ObjectStore + ?Sized>(
        &mut self,
        a: ObjectAddress,
        store: &S,
        now_us: u64,
    ) -> SdoResponse {
        let len = match store.read(a, &mut self.buf) {
            Ok(len) if len <= N => len,
            Ok(_) => return SdoResponse::Abort(a, abort::GENERAL),
            Err(code) => return SdoResponse::Abort(a, code),
        };
        if (1..=4).contains(&len) {
            if let Some(d) = SdoData::new(&self.buf[..len]) {
                return SdoResponse::Upload(a, d);
            }
        }
        self.state = State::Upload {
            a,
            toggle: false,
            pos: 0,
            len,
            last_us: now_us,
        };
        SdoResponse::UploadInit(a, Some(len as u32))
    }
}
