//! Dynamic filter of Sec. IV (issue 4).
