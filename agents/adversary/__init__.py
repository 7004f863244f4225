"""The learned adversary: its windows, training, the teacher, and its use as an attack."""
