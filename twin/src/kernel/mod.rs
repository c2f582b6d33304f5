//! The discrete-event kernel: [`SimTime`], integer milliseconds since the experiment's epoch (a
//! Monday 00:00); the event queue ([`queue`]); the seeded random streams ([`rng`]). No wall clock
//! ever reaches a result; every function of the twin that depends on time takes it as an argument.

pub mod queue;
pub mod rng;

pub use queue::{EventId, EventQueue};
pub use rng::{streams, Seeds, Stream};

pub use events::time::{SimTime, DAY_MS, HOUR_MS, MINUTE_MS, SECOND_MS, WEEK_MS};
