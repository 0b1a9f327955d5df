//! Every message type of the protocol, grouped by the keys they travel on.

pub mod bank;
pub mod fleet;
pub mod learn;
pub mod robot;
pub mod sim;
