//! Performance metrics of the thesis, as pure functions of what was measured.
