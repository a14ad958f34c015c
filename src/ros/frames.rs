//! A one-frame mailbox between the DDS receiver and the detection worker: the
//! receiver never waits, and when frames arrive faster than detection the
//! newest replaces the unprocessed one (counted as a drop).

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Condvar, Mutex};
use std::time::{Duration, Instant};

use crate::interfaces::{CompressedImage, Header, Image};

/// An image message as it arrived.
#[derive(Clone, Debug)]
pub enum IncomingImage {
    Raw(Image),
    Compressed(CompressedImage),
}

impl IncomingImage {
    pub fn header(&self) -> &Header {
        match self {
            IncomingImage::Raw(m) => &m.header,
            IncomingImage::Compressed(m) => &m.header,
        }
    }
}

#[derive(Clone, Debug)]
pub struct Frame {
    pub image: IncomingImage,
    pub received: Instant,
}

#[derive(Default)]
struct State {
    frame: Option<Frame>,
    closed: bool,
}

/// The mailbox, with counters of frames received and dropped.
#[derive(Default)]
pub struct LatestFrame {
    state: Mutex<State>,
    ready: Condvar,
    received: AtomicU64,
    dropped: AtomicU64,
}

impl LatestFrame {
    pub fn new() -> Self {
        Self::default()
    }

    /// Stores `frame`, replacing (and counting as dropped) one not yet taken.
    pub fn put(&self, frame: Frame) {
        self.received.fetch_add(1, Ordering::Relaxed);
        let mut state = self.state.lock().unwrap_or_else(|e| e.into_inner());
        if state.frame.replace(frame).is_some() {
            self.dropped.fetch_add(1, Ordering::Relaxed);
        }
        drop(state);
        self.ready.notify_one();
    }

    /// The newest frame, waiting at most `timeout`; `None` on timeout or when closed.
    pub fn take(&self, timeout: Duration) -> Option<Frame> {
        let state = self.state.lock().unwrap_or_else(|e| e.into_inner());
        let (mut state, _) = self
            .ready
            .wait_timeout_while(state, timeout, |s| s.frame.is_none() && !s.closed)
            .unwrap_or_else(|e| e.into_inner());
        state.frame.take()
    }

    /// Wakes the worker for good.
    pub fn close(&self) {
        self.state.lock().unwrap_or_else(|e| e.into_inner()).closed = true;
        self.ready.notify_all();
    }

    pub fn is_closed(&self) -> bool {
        self.state.lock().unwrap_or_else(|e| e.into_inner()).closed
    }

    pub fn received(&self) -> u64 {
        self.received.load(Ordering::Relaxed)
    }

    pub fn dropped(&self) -> u64 {
        self.dropped.load(Ordering::Relaxed)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::Arc;

    fn frame(sec: i32) -> Frame {
        let mut img = Image::default();
        img.header.stamp.sec = sec;
        Frame {
            image: IncomingImage::Raw(img),
            received: Instant::now(),
        }
    }

    #[test]
    fn newest_frame_wins_and_drops_are_counted() {
        let slot = LatestFrame::new();
        slot.put(frame(1));
        slot.put(frame(2));
        slot.put(frame(3));
        let got = slot.take(Duration::from_millis(10)).unwrap();
        assert_eq!(got.image.header().stamp.sec, 3);
        assert_eq!((slot.received(), slot.dropped()), (3, 2));
        assert!(slot.take(Duration::from_millis(10)).is_none());
        slot.put(frame(4));
        assert_eq!(
            slot.take(Duration::ZERO).unwrap().image.header().stamp.sec,
            4
        );
        assert_eq!(slot.dropped(), 2);
    }

    #[test]
    fn a_waiting_worker_wakes_on_put_and_on_close() {
        let slot = Arc::new(LatestFrame::new());
        let s = slot.clone();
        let waiter = std::thread::spawn(move || s.take(Duration::from_secs(10)));
        std::thread::sleep(Duration::from_millis(20));
        slot.put(frame(7));
        assert_eq!(waiter.join().unwrap().unwrap().image.header().stamp.sec, 7);
        let s = slot.clone();
        let waiter = std::thread::spawn(move || s.take(Duration::from_secs(10)));
        slot.close();
        assert!(waiter.join().unwrap().is_none());
        assert!(slot.is_closed());
    }
}
