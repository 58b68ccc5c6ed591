"""Tests of the whole ephemeral G-code pipeline (SPEC §5–§6): read, split, compensate, write,
verify, on real programs and real Pinocchio machines."""
