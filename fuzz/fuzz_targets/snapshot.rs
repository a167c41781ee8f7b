//! Raw snapshot bytes → intake (copy_validated, clock check) → engine, with
//! the answer's invariants; the harness is `tests/src/fuzz.rs`.
#![no_main]

#[allow(dead_code, missing_docs)]
#[path = "../../tests/src/fuzz.rs"]
mod harness;

use libfuzzer_sys::fuzz_target;
use std::cell::RefCell;

thread_local! {
    static H: RefCell<harness::Harness> = RefCell::new(harness::Harness::new());
}

fuzz_target!(|data: &[u8]| {
    H.with(|h| {
        h.borrow_mut().run(data);
    });
});
