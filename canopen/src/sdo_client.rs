//! The SDO client (CiA 301 §7.2.4.3): one upload or download at a time,
//! expedited or segmented, for the master and for tools (`host sdo read`
//! / `write`).
//!
//! Sans-I/O: [`SdoClient::upload`] / [`SdoClient::download`] give the first
//! frame to send; every received frame goes to [`SdoClient::on_frame`] and
//! time to [`SdoClient::poll`]; each hands back a [`Step`]: a frame to send
//! and, when the transfer is over, its [`Outcome`] or [`SdoError`]. The
//! uploaded bytes are [`SdoClient::data`] (up to `N` bytes; a longer value
//! is aborted with `0x05040005`).
//!
//! A download of 1 to 4 bytes is expedited (with size indication) unless
//! [`Mode::Segmented`] is asked for; a longer or empty one is segmented
//! with the size indicated. The client checks what CiA 301 lets it check:
//! the toggle bit (`0x05030000`), the command specifier (`0x05040001`),
//! the indicated size against the data (`0x06070012` / `0x06070013`), the
//! response time (`0x05040000`); each such refusal sends an abort to the
//! server and ends the transfer with [`SdoError::Protocol`].

use crate::cob_id::SDO_TX_BASE;
use crate::sdo::{abort, ObjectAddress, SdoData, SdoRequest, SdoResponse, SdoSegment};
use crate::{standard_id, EncodeError, NodeId};

/// How a download is sent.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    /// Expedited for 1 to 4 bytes, segmented otherwise.
    Auto,
    /// Segmented whatever the length.
    Segmented,
}

/// What a finished transfer did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Outcome {
    /// The value was read: [`SdoClient::data`], this many bytes.
    Uploaded(usize),
    /// The value was written.
    Downloaded,
}

/// Why a transfer failed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SdoError {
    /// The server aborted with this code.
    Aborted(u32),
    /// The client aborted (the server broke the protocol): the code sent.
    Protocol(u32),
    /// No response within the timeout (abort `0x05040000` sent).
    Timeout,
    /// A transfer is already in progress.
    Busy,
    /// The data does not fit the client's buffer or the size field.
    TooLong,
    /// The frame type refused the frame.
    Frame(EncodeError),
}

/// What a call hands back.
#[derive(Debug, Clone, PartialEq)]
pub struct Step<F> {
    /// The frame to send.
    pub frame: Option<F>,
    /// The end of the transfer.
    pub done: Option<Result<Outcome, SdoError>>,
}

impl<F> Step<F> {
    const fn idle() -> Self {
        Step {
            frame: None,
            done: None,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum State {
    Idle,
    /// Initiate upload sent.
    UploadInit,
    /// Upload segment request with `toggle` sent; `size` as indicated.
    UploadSegments {
        toggle: bool,
        size: Option<u32>,
    },
    /// Expedited download sent.
    DownloadExpedited,
    /// Initiate of a segmented download sent.
    DownloadInit,
    /// Download segment with `toggle` sent, `pos` bytes sent with it.
    DownloadSegments {
        toggle: bool,
        pos: usize,
        last: bool,
    },
}

/// An SDO client of server `node`, with an `N`-byte buffer.
#[derive(Debug, Clone)]
pub struct SdoClient<const N: usize> {
    node: NodeId,
    timeout_us: u64,
    state: State,
    address: ObjectAddress,
    buf: [u8; N],
    len: usize,
    sent_us: u64,
}

impl<const N: usize> SdoClient<N> {
    /// A client of `node` that waits `timeout_us` for each response.
    pub const fn new(node: NodeId, timeout_us: u64) -> Self {
        SdoClient {
            node,
            timeout_us,
            state: State::Idle,
            address: ObjectAddress::new(0, 0),
            buf: [0; N],
            len: 0,
            sent_us: 0,
        }
    }

    /// The server.
    pub fn node(&self) -> NodeId {
        self.node
    }

    /// `true` while a transfer is in progress.
    pub fn is_busy(&self) -> bool {
        self.state != State::Idle
    }

    /// The bytes of the last upload (or those of the download in progress).
    pub fn data(&self) -> &[u8] {
        &self.buf[..self.len]
    }

    fn request<F: embedded_can::Frame>(&self, req: SdoRequest) -> Result<F, SdoError> {
        req.encode(self.node).map_err(SdoError::Frame)
    }

    /// Begins reading `a`: the initiate frame to send.
    pub fn upload<F: embedded_can::Frame>(
        &mut self,
        a: ObjectAddress,
        now_us: u64,
    ) -> Result<F, SdoError> {
        if self.is_busy() {
            return Err(SdoError::Busy);
        }
        let f = self.request(SdoRequest::Upload(a))?;
        self.address = a;
        self.len = 0;
        self.state = State::UploadInit;
        self.sent_us = now_us;
        Ok(f)
    }

    /// Begins writing `data` to `a`: the first frame to send.
    pub fn download<F: embedded_can::Frame>(
        &mut self,
        a: ObjectAddress,
        data: &[u8],
        mode: Mode,
        now_us: u64,
    ) -> Result<F, SdoError> {
        if self.is_busy() {
            return Err(SdoError::Busy);
        }
        if data.len() > N || data.len() as u64 > u32::MAX as u64 {
            return Err(SdoError::TooLong);
        }
        let (req, state) = match (mode, SdoData::new(data)) {
            (Mode::Auto, Some(d)) => (SdoRequest::Download(a, d), State::DownloadExpedited),
            _ => (
                SdoRequest::DownloadInit(a, Some(data.len() as u32)),
                State::DownloadInit,
            ),
        };
        let f = self.request(req)?;
        self.buf[..data.len()].copy_from_slice(data);
        self.len = data.len();
        self.address = a;
        self.state = state;
        self.sent_us = now_us;
        Ok(f)
    }

    /// Ends the transfer.
    fn finish<F>(&mut self, r: Result<Outcome, SdoError>, frame: Option<F>) -> Step<F> {
        self.state = State::Idle;
        Step {
            frame,
            done: Some(r),
        }
    }

    /// Aborts with `code`: the abort frame, and [`SdoError::Protocol`].
    fn abort<F: embedded_can::Frame>(&mut self, code: u32) -> Step<F> {
        let f = self.request(SdoRequest::Abort(self.address, code)).ok();
        self.finish(Err(SdoError::Protocol(code)), f)
    }

    fn send<F: embedded_can::Frame>(&mut self, req: SdoRequest, now_us: u64) -> Step<F> {
        match self.request(req) {
            Ok(f) => {
                self.sent_us = now_us;
                Step {
                    frame: Some(f),
                    done: None,
                }
            }
            Err(e) => self.finish(Err(e), None),
        }
    }

    /// Times a transfer out: after `timeout_us` without a response, the
    /// abort frame (`0x05040000`) and [`SdoError::Timeout`].
    pub fn poll<F: embedded_can::Frame>(&mut self, now_us: u64) -> Step<F> {
        if !self.is_busy() || now_us.saturating_sub(self.sent_us) <= self.timeout_us {
            return Step::idle();
        }
        let f = self
            .request(SdoRequest::Abort(self.address, abort::TIMEOUT))
            .ok();
        self.finish(Err(SdoError::Timeout), f)
    }

    /// Handles a received frame; frames other than the server's responses
    /// are ignored.
    pub fn on_frame<F: embedded_can::Frame>(&mut self, frame: &F, now_us: u64) -> Step<F> {
        let ours = standard_id(frame).is_ok_and(|id| id == SDO_TX_BASE + self.node.get() as u16);
        if !ours || !self.is_busy() || frame.is_remote_frame() {
            return Step::idle();
        }
        let Ok(resp) = SdoResponse::decode(frame) else {
            return self.abort(abort::BAD_COMMAND);
        };
        self.on_response(resp, now_us)
    }

    /// Handles a decoded response of the server.
    pub fn on_response<F: embedded_can::Frame>(
        &mut self,
        resp: SdoResponse,
        now_us: u64,
    ) -> Step<F> {
        if let SdoResponse::Abort(_, code) = resp {
            if self.is_busy() {
                return self.finish(Err(SdoError::Aborted(code)), None);
            }
            return Step::idle();
        }
        if resp.address().is_some_and(|a| a != self.address) {
            // The answer to another request (a stale one): not ours.
            return Step::idle();
        }
        match (self.state, resp) {
            (State::UploadInit, SdoResponse::Upload(_, d)) => {
                if d.len() > N {
                    return self.abort(abort::OUT_OF_MEMORY);
                }
                self.buf[..d.len()].copy_from_slice(d.bytes());
                self.len = d.len();
                self.finish(Ok(Outcome::Uploaded(d.len())), None)
            }
            (State::UploadInit, SdoResponse::UploadInit(_, size)) => {
                if size.is_some_and(|s| s as u64 > N as u64) {
                    return self.abort(abort::OUT_OF_MEMORY);
                }
                self.state = State::UploadSegments {
                    toggle: false,
                    size,
                };
                self.send(SdoRequest::UploadSegment { toggle: false }, now_us)
            }
            (
                State::UploadSegments { toggle, size },
                SdoResponse::UploadSegment {
                    toggle: t,
                    last,
                    data,
                },
            ) => {
                if t != toggle {
                    return self.abort(abort::TOGGLE);
                }
                let end = self.len + data.len();
                if size.is_some_and(|s| end as u64 > s as u64) {
                    return self.abort(abort::LENGTH_TOO_HIGH);
                }
                if end > N {
                    return self.abort(abort::OUT_OF_MEMORY);
                }
                self.buf[self.len..end].copy_from_slice(data.bytes());
                self.len = end;
                if !last {
                    self.state = State::UploadSegments {
                        toggle: !toggle,
                        size,
                    };
                    return self.send(SdoRequest::UploadSegment { toggle: !toggle }, now_us);
                }
                if size.is_some_and(|s| (end as u64) < s as u64) {
                    return self.abort(abort::LENGTH_TOO_LOW);
                }
                self.finish(Ok(Outcome::Uploaded(end)), None)
            }
            (State::DownloadExpedited, SdoResponse::Download(_)) => {
                self.finish(Ok(Outcome::Downloaded), None)
            }
            (State::DownloadInit, SdoResponse::Download(_)) => self.next_segment(false, 0, now_us),
            (
                State::DownloadSegments { toggle, pos, last },
                SdoResponse::DownloadSegment { toggle: t },
            ) => {
                if t != toggle {
                    return self.abort(abort::TOGGLE);
                }
                if last {
                    return self.finish(Ok(Outcome::Downloaded), None);
                }
                self.next_segment(!toggle, pos, now_us)
            }
            _ => self.abort(abort::BAD_COMMAND),
        }
    }

    /// Sends the segment of the download from byte `pos` with `toggle`.
    fn next_segment<F: embedded_can::Frame>(
        &mut self,
        toggle: bool,
        pos: usize,
        now_us: u64,
    ) -> Step<F> {
        let end = self.len.min(pos + 7);
        let data = SdoSegment::new(&self.buf[pos..end]).unwrap_or(SdoSegment::EMPTY);
        let last = end == self.len;
        self.state = State::DownloadSegments {
            toggle,
            pos: end,
            last,
        };
        self.send(SdoRequest::DownloadSegment { toggle, last, data }, now_us)
    }
}
