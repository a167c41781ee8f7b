//! energy (in progress)
