//! TISS loader (todo)
