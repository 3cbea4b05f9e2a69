//! Campaigns: N touchdowns flown through the real supervisor and scored against the truth.
//!
//! - [`scoring`]: which touchdown states to command and how the flights score (pure functions
//!   of the funnel, the truth and the seed; it never trusts the supervisor).
//! - [`run`]: the campaign run, which starts the supervisor, aircraft and recorder processes,
//!   follows them and writes `campaign.json` and `campaign.png`.
//!
//! The processes it starts are held by `crate::children` (shared with replay).

pub mod error;
pub mod run;
pub mod scoring;

pub use error::CampaignError;
pub use scoring::{
    NEAR_BAND, ScoringError, WINDOW_HALF_WIDTHS, commands, default_window, funnel_box_deg, score,
};
