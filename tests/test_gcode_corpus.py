"""LinuxCNC's own example and test programs, read by rs274 and by us: every program rs274
reads to the end gives the same motions here (or is refused by design, or differs in a
way tests/linuxcnc_corpus.py names and explains), and every program rs274 refuses is
refused here at the same line."""

from functools import cache

import pytest

from . import linuxcnc_corpus as corpus
from . import rs274_oracle as oracle

PROGRAMS = corpus.programs()
pytestmark = [
    pytest.mark.skipif(oracle.RS274 is None, reason=oracle.SKIP_REASON),
    pytest.mark.skipif(not PROGRAMS, reason=corpus.ABSENT),
]


@cache
def outcome_of(rel: str):
    """Each program compared once per session (the tests below share the outcomes)."""
    return corpus.run(rel, PROGRAMS[rel])


@pytest.mark.parametrize("rel", PROGRAMS)
def test_reads_as_linuxcnc_reads(rel):
    outcome = outcome_of(rel)
    assert outcome.kind in (
        "agree",
        "refused-alike",
        "design",
        "known",
        "rs274-timeout",
        "rs274-python",
    ), outcome.detail
    if outcome.kind == "known":  # a named difference must still be there, or its entry goes
        assert outcome.program in corpus.KNOWN


def test_the_known_differences_are_still_differences():
    present = [rel for rel in corpus.KNOWN if rel in PROGRAMS]
    assert present, "none of the known differences' programs is here"
    for rel in present:
        outcome = outcome_of(rel)
        assert outcome.kind == "known", (rel, outcome.kind)


def test_the_corpus_is_mostly_read_alike():
    """Most of what rs274 reads agrees move for move (guards against a harness that
    silently classifies everything away)."""
    outcomes = [outcome_of(rel) for rel in PROGRAMS]
    reads = [o for o in outcomes if o.rs274_reads]
    agree = [o for o in reads if o.kind == "agree"]
    assert len(reads) >= 180 and len(agree) >= 0.9 * len(reads) - 20
