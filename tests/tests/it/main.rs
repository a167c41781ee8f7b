//! Integration tests: each starts the real `plannerd` on its own service.

mod c_client;
mod common;
mod crates;
mod daemon_cli;
mod deadline;
mod explain_replay;
mod hostile;
mod lifecycle;
mod load;
mod newcomer;
mod online;
mod parallel;
mod python;
mod record;
mod reliability;
mod reload;
mod roundtrip;
mod sim_ipc;
mod soak;
mod tutorial;
