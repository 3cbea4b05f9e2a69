//! Deterministic seeds: every random draw of a run (a flight's command, its gusts, its sensor
//! noise and link faults, its sensor biases) comes from one campaign seed, a flight id and a
//! named stream, so a campaign is reproduced exactly from its seed.
//!
//! A leaf: it imports nothing from this crate, and never draws a random number itself.

/// The independent random streams of one flight (the `stream` of [`flight_seed`]). The values
/// are part of what a seed means: changing one changes every campaign's results.
pub mod stream {
    /// The flight plan's gusts (`aircraft::FlightPlan`).
    pub const GUSTS: u64 = 1;
    /// Sensor noise and link faults of the flight's telemetry.
    pub const NOISE: u64 = 2;
    /// The flight's sensor biases, drawn within the sensor model's bounds.
    pub const BIASES: u64 = 3;
    /// The commanded touchdown state (campaign commands, uniform aircraft commands).
    pub const COMMAND: u64 = 7;
}

/// Deterministic per-flight seeds from a campaign seed (SplitMix64).
pub fn flight_seed(campaign_seed: u64, flight_id: u32, stream: u64) -> u64 {
    let mut z = campaign_seed
        ^ (u64::from(flight_id).wrapping_mul(0x9E37_79B9_7F4A_7C15))
        ^ stream.wrapping_mul(0xD1B5_4A32_D192_ED03);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn flight_seeds_differ_by_flight_and_stream() {
        let a = flight_seed(1, 0, 0);
        assert_ne!(a, flight_seed(1, 1, 0));
        assert_ne!(a, flight_seed(1, 0, 1));
        assert_ne!(a, flight_seed(2, 0, 0));
        assert_eq!(a, flight_seed(1, 0, 0));
    }

    #[test]
    fn the_streams_are_distinct() {
        let s = [
            stream::GUSTS,
            stream::NOISE,
            stream::BIASES,
            stream::COMMAND,
        ];
        for (i, a) in s.iter().enumerate() {
            assert!(s.iter().skip(i + 1).all(|b| b != a));
        }
    }
}
