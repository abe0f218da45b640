//! The co-processor link: System 2 as the control loop sees it when it runs elsewhere (a
//! co-processor on the `mcu` profile, a lower-priority inference task on `edge`).
//!
//! A request carries a sequence number, the frame x_i, the previous motion and the noise
//! seed; a response carries the sequence number it answers, the forecast and the CRC-32 of
//! the forecast. [`LinkForecaster`] is the controller's [`Forecaster`]: at a forecast step it
//! hands the controller the newest valid answer ([`Freshness::Fresh`]), or, while System 2 is
//! late, the last valid forecast again ([`Freshness::Kept`]), and posts the next request;
//! while an answer waits it asks the controller for an early forecast step
//! ([`Forecaster::fresh_pending`]). A request unanswered for `timeout_ticks` is given up; a
//! forecast older than `stop_age_ticks` is no longer handed out ([`Error::Expired`]); before
//! the first answer the link is [`Error::NotReady`].

use half::f16;
use ltm_core::config::{self, ImageShape};
use ltm_core::control::{ForecastInput, Forecaster, Freshness};
use ltm_core::error::{Error, Slot, Stage, check_len};
use ltm_core::scalar::all_finite;

use crate::bus::crc_f16;

/// Link timing, in ticks of the control loop.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LinkConfig {
    /// A request unanswered this long is given up (and counted).
    pub timeout_ticks: u64,
    /// A forecast older than this makes the supervisor slow down.
    pub max_age_ticks: u64,
    /// A forecast older than this is not used: the supervisor stops.
    pub stop_age_ticks: u64,
}

/// Link counters.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct LinkStats {
    /// Requests posted.
    pub requests: u32,
    /// Valid forecasts received.
    pub delivered: u32,
    /// Forecast steps at which System 2 was late (the last forecast was kept).
    pub late: u32,
    /// Requests given up after the timeout.
    pub timeouts: u32,
    /// Answers whose CRC did not match.
    pub bad_crc: u32,
    /// Answers to a request that was no longer in flight.
    pub bad_seq: u32,
    /// Answers with NaN/Inf.
    pub non_finite: u32,
}

/// A request as the co-processor reads it.
#[derive(Debug)]
pub struct Request<'r> {
    /// Sequence number to answer with.
    pub seq: u32,
    /// Tick it was posted at.
    pub tick: u64,
    /// Noise seed.
    pub seed: u64,
    /// x_i, `H×W×3`.
    pub frame: &'r [u8],
    /// Encoded y(i, i−k); `None`: zero motion.
    pub prev: Option<&'r [f16]>,
}

/// Storage of one link end.
#[derive(Debug)]
pub struct LinkBuffers<'a> {
    /// Request frame.
    pub tx_frame: &'a mut [u8],
    /// Request previous motion.
    pub tx_prev: &'a mut [f16],
    /// Response forecast.
    pub rx: &'a mut [f16],
    /// The last valid forecast.
    pub last: &'a mut [f16],
}

/// System 2 over the link (see the module docs).
#[derive(Debug)]
pub struct LinkForecaster<'a> {
    shape: ImageShape,
    cfg: LinkConfig,
    bufs: LinkBuffers<'a>,
    now: u64,
    next_seq: u32,
    tx: Option<(u32, u64, u64, bool)>,
    in_flight: Option<(u32, u64)>,
    rx: Option<(u32, u32)>,
    last_at: Option<u64>,
    /// Counters.
    pub stats: LinkStats,
}

impl<'a> LinkForecaster<'a> {
    /// A link for `shape`; buffers are checked against it.
    pub fn new(shape: ImageShape, cfg: LinkConfig, bufs: LinkBuffers<'a>) -> Result<Self, Error> {
        config::validate_shape(shape)?;
        let (f, n) = (config::frame_len(shape), config::flow_len(shape));
        check_len(Slot::Frame, f, bufs.tx_frame.len())?;
        check_len(Slot::PrevMotion, n, bufs.tx_prev.len())?;
        check_len(Slot::Forecast, n, bufs.rx.len())?;
        check_len(Slot::Forecast, n, bufs.last.len())?;
        if cfg.timeout_ticks == 0 || cfg.max_age_ticks == 0 || cfg.stop_age_ticks < cfg.max_age_ticks {
            return Err(Error::Config("link: timeout and max age ≥ 1 tick, stop age ≥ max age"));
        }
        Ok(LinkForecaster {
            shape,
            cfg,
            bufs,
            now: 0,
            next_seq: 1,
            tx: None,
            in_flight: None,
            rx: None,
            last_at: None,
            stats: LinkStats::default(),
        })
    }

    /// Forgets the episode's forecasts and requests.
    pub fn reset(&mut self) {
        self.tx = None;
        self.in_flight = None;
        self.rx = None;
        self.last_at = None;
    }

    /// The configuration.
    pub fn config(&self) -> &LinkConfig {
        &self.cfg
    }

    /// Start of a tick: sets the time and gives up a request past the timeout (`true` then).
    pub fn service(&mut self, now: u64) -> bool {
        self.now = now;
        let mut timed_out = false;
        if let Some((_, sent)) = self.in_flight
            && now.saturating_sub(sent) > self.cfg.timeout_ticks
        {
            self.in_flight = None;
            self.tx = None;
            self.stats.timeouts += 1;
            timed_out = true;
        }
        timed_out
    }

    /// Ticks since the last valid forecast arrived.
    pub fn forecast_age(&self) -> Option<u64> {
        self.last_at.map(|t| self.now.saturating_sub(t))
    }

    /// Whether a request is in flight.
    pub fn busy(&self) -> bool {
        self.in_flight.is_some()
    }

    /// Co-processor side: takes the posted request, if any.
    pub fn take_request(&mut self) -> Option<Request<'_>> {
        let (seq, tick, seed, has_prev) = self.tx.take()?;
        Some(Request {
            seq,
            tick,
            seed,
            frame: self.bufs.tx_frame,
            prev: if has_prev { Some(&*self.bufs.tx_prev) } else { None },
        })
    }

    /// Co-processor side: writes the answer to `seq` with the CRC it computed. A payload of
    /// the wrong length is dropped.
    pub fn respond(&mut self, seq: u32, payload: &[f16], crc: u32) {
        if payload.len() == self.bufs.rx.len() {
            self.bufs.rx.copy_from_slice(payload);
            self.rx = Some((seq, crc));
        }
    }

    /// Takes a waiting answer: `Ok(true)` for a new valid forecast (now in `last`).
    fn poll(&mut self) -> Result<bool, Error> {
        let Some((seq, crc)) = self.rx.take() else { return Ok(false) };
        match self.in_flight {
            Some((s, _)) if s == seq => {}
            _ => {
                self.stats.bad_seq += 1;
                return Ok(false);
            }
        }
        self.in_flight = None;
        if crc_f16(self.bufs.rx) != crc {
            self.stats.bad_crc += 1;
            return Ok(false);
        }
        if !all_finite(self.bufs.rx) {
            self.stats.non_finite += 1;
            return Err(Error::NonFinite(Stage::Denoiser));
        }
        self.bufs.last.copy_from_slice(self.bufs.rx);
        self.last_at = Some(self.now);
        self.stats.delivered += 1;
        Ok(true)
    }

    fn post(&mut self, frame: &[u8], prev: Option<&[f16]>, seed: u64) {
        let seq = self.next_seq;
        self.next_seq = self.next_seq.wrapping_add(1).max(1);
        self.bufs.tx_frame.copy_from_slice(frame);
        if let Some(p) = prev {
            self.bufs.tx_prev.copy_from_slice(p);
        }
        self.tx = Some((seq, self.now, seed, prev.is_some()));
        self.in_flight = Some((seq, self.now));
        self.stats.requests += 1;
    }
}

impl Forecaster for LinkForecaster<'_> {
    fn shape(&self) -> ImageShape {
        self.shape
    }

    fn forecast(&mut self, input: &ForecastInput<'_>, out: &mut [f16]) -> Result<Freshness, Error> {
        // the text embedding does not travel: the co-processor has its own copy
        let ForecastInput { frame, prev, seed, .. } = *input;
        check_len(Slot::Frame, self.bufs.tx_frame.len(), frame.len())?;
        check_len(Slot::Forecast, self.bufs.last.len(), out.len())?;
        if let Some(p) = prev {
            check_len(Slot::PrevMotion, self.bufs.tx_prev.len(), p.len())?;
        }
        let fresh = self.poll()?;
        if !fresh && self.in_flight.is_none() {
            self.post(frame, prev, seed);
        }
        match self.last_at {
            None => Err(Error::NotReady),
            Some(at) if !fresh && self.now.saturating_sub(at) > self.cfg.stop_age_ticks => Err(Error::Expired),
            Some(_) => {
                out.copy_from_slice(self.bufs.last);
                if fresh {
                    Ok(Freshness::Fresh)
                } else {
                    self.stats.late += 1;
                    Ok(Freshness::Kept)
                }
            }
        }
    }

    fn fresh_pending(&self) -> bool {
        matches!((self.rx, self.in_flight), (Some((r, _)), Some((s, _))) if r == s)
    }
}

#[cfg(test)]
mod tests {
    extern crate std;
    use super::*;
    use ltm_core::config::ImageShape;

    const S: ImageShape = ImageShape { height: 8, width: 8 };

    struct Store {
        f: [u8; 192],
        p: [f16; 128],
        r: [f16; 128],
        l: [f16; 128],
    }

    fn link(s: &mut Store) -> LinkForecaster<'_> {
        let cfg = LinkConfig { timeout_ticks: 3, max_age_ticks: 5, stop_age_ticks: 8 };
        let bufs = LinkBuffers { tx_frame: &mut s.f, tx_prev: &mut s.p, rx: &mut s.r, last: &mut s.l };
        LinkForecaster::new(S, cfg, bufs).unwrap()
    }

    #[test]
    fn answers_are_matched_checked_and_kept() {
        let mut s = Store { f: [0; 192], p: [f16::ZERO; 128], r: [f16::ZERO; 128], l: [f16::ZERO; 128] };
        let mut l = link(&mut s);
        let (frame, mut out, text) = ([1u8; 192], [f16::ZERO; 128], [f16::ZERO; 384]);
        l.service(0);
        assert_eq!(
            l.forecast(&ForecastInput { frame: &frame, prev: None, text: &text, seed: 7 }, &mut out),
            Err(Error::NotReady),
            "nothing yet"
        );
        let r = l.take_request().unwrap();
        assert_eq!((r.seq, r.seed, r.prev.is_none()), (1, 7, true));
        let good = [f16::from_f32(0.5); 128];
        // a corrupted answer is dropped and the request posted again
        l.respond(1, &good, crc_f16(&good) ^ 1);
        l.service(1);
        assert!(l.forecast(&ForecastInput { frame: &frame, prev: None, text: &text, seed: 8 }, &mut out).is_err());
        assert_eq!(l.stats.bad_crc, 1);
        let seq = l.take_request().unwrap().seq;
        l.respond(seq, &good, crc_f16(&good));
        l.service(2);
        assert!(l.fresh_pending());
        assert_eq!(
            l.forecast(&ForecastInput { frame: &frame, prev: None, text: &text, seed: 9 }, &mut out),
            Ok(Freshness::Fresh)
        );
        assert_eq!(out[0].to_f32(), 0.5);
        assert!(!l.fresh_pending());
        // late: the last forecast again, a request goes out
        l.service(3);
        assert_eq!(
            l.forecast(&ForecastInput { frame: &frame, prev: None, text: &text, seed: 10 }, &mut out),
            Ok(Freshness::Kept)
        );
        assert!(l.busy());
        // NaN answer → rejected with a named error
        let seq = l.take_request().unwrap().seq;
        let mut bad = good;
        bad[3] = f16::NAN;
        l.respond(seq, &bad, crc_f16(&bad));
        l.service(4);
        assert_eq!(
            l.forecast(&ForecastInput { frame: &frame, prev: None, text: &text, seed: 11 }, &mut out),
            Err(Error::NonFinite(Stage::Denoiser))
        );
        // silence: timeout, then expiry
        l.service(5);
        let _ = l.forecast(&ForecastInput { frame: &frame, prev: None, text: &text, seed: 12 }, &mut out);
        assert!(l.busy());
        assert!(l.service(9), "timed out");
        l.service(11);
        assert_eq!(
            l.forecast(&ForecastInput { frame: &frame, prev: None, text: &text, seed: 13 }, &mut out),
            Err(Error::Expired)
        );
        // an answer to a given-up request is ignored
        l.service(20);
        l.respond(1, &good, crc_f16(&good));
        let _ = l.forecast(&ForecastInput { frame: &frame, prev: None, text: &text, seed: 14 }, &mut out);
        assert_eq!(l.stats.bad_seq, 1);
    }
}
