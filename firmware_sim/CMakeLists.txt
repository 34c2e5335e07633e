# Portable firmware core (C99) and its tests: filled in by the exoskeleton-link work.
