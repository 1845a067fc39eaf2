"""Support shared by the FMU slave classes (not part of any model's equations)."""
