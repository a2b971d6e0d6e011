//! Footfall messages, key expressions and Zenoh session arguments.
