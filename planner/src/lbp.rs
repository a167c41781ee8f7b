//! lbp (in progress)
