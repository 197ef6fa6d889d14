//! MuJoCo environments (filled by a later issue).
