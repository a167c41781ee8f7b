//! plannerd (the daemon lands with the server issue).

fn main() {}
