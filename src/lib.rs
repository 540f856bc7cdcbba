//! The `crowd` package's library: what the command line and the root tests share.

pub mod validate;
