//! The bytes side of the supervisor: raw chunks through the frame decoder, one CRC-valid
//! frame at a time mapped to an [`Input`] and stepped, the sender's sequence gaps remembered
//! (a lost frame may have been the first ON_GROUND report). The state machine itself is
//! [`Supervisor::step`]; nothing here decides.

use super::{GAPS_KEPT, Supervisor};
use crate::decision::Decision;
use crate::decoder::RawFrame;
use crate::input::{Input, input_from_frame};

impl Supervisor {
    /// Feed raw bytes (any chunking) received at `now_us`; `emit` receives every decision in
    /// order. Staleness is checked after the chunk is processed.
    pub fn push_bytes_with(&mut self, bytes: &[u8], now_us: u64, mut emit: impl FnMut(Decision)) {
        let mut decoder = core::mem::take(&mut self.rt.decoder);
        decoder.push(bytes, |frame| {
            if let Some(d) = self.handle_frame(&frame, now_us) {
                emit(d);
            }
        });
        self.rt.decoder = decoder;
        if let Some(d) = self.step(Input::Tick, now_us) {
            emit(d);
        }
    }

    /// Feed raw bytes received at `now_us`; returns the last decision they caused (a chunk
    /// normally causes at most one; use [`Supervisor::push_bytes_with`] to see all).
    pub fn push_bytes(&mut self, bytes: &[u8], now_us: u64) -> Option<Decision> {
        let mut last = None;
        self.push_bytes_with(bytes, now_us, |d| last = Some(d));
        last
    }

    /// Sequence gaps of the telemetry's sender (the sender of the attitude; frames of other
    /// senders, e.g. a ground station or recorded decisions, have their own counters and are
    /// not tracked).
    fn track_sequence(&mut self, frame: &RawFrame<'_>, now_us: u64) {
        let sender = (frame.system_id, frame.component_id);
        let is_attitude = crate::input::is_attitude_message(frame.message_id);
        match self.rt.last_sequence {
            Some((s, last, before_us)) if s == sender && frame.sequence != last.wrapping_add(1) => {
                if let Some(slot) = self.rt.gaps_us.get_mut(self.rt.gaps_head) {
                    *slot = before_us;
                }
                self.rt.gaps_head = (self.rt.gaps_head + 1) % GAPS_KEPT;
            }
            Some((s, _, _)) if s == sender => {}
            Some(_) if !is_attitude => return,
            _ => {}
        }
        self.rt.last_sequence = Some((sender, frame.sequence, now_us));
    }

    /// Map one CRC-valid frame to an input and step.
    fn handle_frame(&mut self, frame: &RawFrame<'_>, now_us: u64) -> Option<Decision> {
        if let Some(sys) = self.config.source_system
            && frame.system_id != sys
        {
            self.rt.counters.foreign_system = self.rt.counters.foreign_system.saturating_add(1);
            return None;
        }
        self.track_sequence(frame, now_us);
        let input = match input_from_frame(frame) {
            Ok(i) => i,
            Err(_) => {
                self.rt.counters.malformed = self.rt.counters.malformed.saturating_add(1);
                return None;
            }
        };
        match input {
            Some(i) => self.step(i, now_us),
            None => {
                self.rt.counters.ignored = self.rt.counters.ignored.saturating_add(1);
                None
            }
        }
    }
}
