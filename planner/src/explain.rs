//! The full problem and solution of one plan, for checking the maths
//! outside the program (`plannerd explain`).

use serde::Serialize;

/// Everything `plannerd explain --dump` writes (see DESIGN §4 for keys).
#[derive(Debug, Clone, Default, Serialize)]
pub struct Explanation {
    /// Effective parameters.
    pub params: serde_json::Value,
    /// Stage reached.
    pub stage: u8,
}
