"""Motion: a program's canonical moves in, placed on the plate by the fixture, turned into
a geometric path and timed within every machine limit; sampled machine positions out."""
