"""Motion synthesis (§3, §4): paths, beam search, value tables and steering sessions, the measures of a sequence."""
