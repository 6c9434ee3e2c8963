"""The session methods the studio added: undo_step / redo_step (a redo stack in the database) and replace."""

from __future__ import annotations

import numpy as np
import pytest

from evolution.errors import EvolutionError
from evolution.genome import Genome, MainPath
from evolution.session import NewIndividual, Session


def _g(x: float) -> Genome:
    return Genome("mouth", tuple(MainPath("translation", (x, 0.0, float(k))) for k in range(3)))


def _add(s: Session, n: int, base: float = 0.0, parents=()) -> list[int]:
    return s.add([NewIndividual(_g(base + i), "random", {}, tuple(parents)) for i in range(n)])


@pytest.fixture
def session(tmp_path):
    with Session(tmp_path / "s") as s:
        yield s


def test_redo_brings_back_undone_actions_in_reverse_order(session):
    """Bug caught: redo restoring the oldest undone action first (two undos, one redo gave the wrong state)."""
    a = _add(session, 2)
    b = _add(session, 2, 10)
    session.adopt([b[0]])
    assert session.undo_step() and session.undo_step()  # undo adopt, undo b
    assert session.descendants == a and session.population == []
    assert session.redo_step()
    assert session.descendants == b and session.population == []  # b is back, the adopt not yet
    assert session.redo_step()
    assert session.population == [b[0]]
    assert not session.redo_step() and not session.can_redo()


def test_a_new_action_after_undo_clears_redo(session):
    """Bug caught: redo reviving an action undone before a newer one (the abandoned branch came back)."""
    a = _add(session, 2)
    _add(session, 2, 10)
    session.undo_step()
    c = _add(session, 2, 20)
    assert not session.can_redo()
    assert not session.redo_step()
    assert session.descendants == c
    # undoing the new action makes it (and only it) redoable: the abandoned one stays gone
    session.undo_step()
    assert session.descendants == a
    assert session.redo_step() and session.descendants == c
    assert not session.redo_step()


def test_undo_step_is_undo_for_every_reader(session, tmp_path):
    """Bug caught: a step-undone save or rating still counting (readers testing undone = 1)."""
    ids = _add(session, 3)
    session.save("smile", ids[1])
    session.rate(ids[2], 0.5)
    session.undo_step()  # the rating
    session.undo_step()  # the save
    assert session.saved() == {} and session.ratings() == {}
    assert [u for _, _, u in session.history()] == [False, True, True]
    session.redo_step()
    assert session.saved() == {"smile": ids[1]} and session.ratings() == {}
    session.close()
    with Session(tmp_path / "s") as again:  # the redo stack is in the database, not in memory
        assert again.can_redo() and again.redo_step()
        assert again.ratings() == {ids[2]: 0.5}


def test_plain_undo_is_never_redone(session):
    """Bug caught: redo_step reviving an action undone by the core's undo() (whose order is unknown)."""
    _add(session, 2)
    session.undo()
    assert not session.can_redo() and not session.redo_step()


def test_replace_puts_the_new_individual_in_the_old_ones_place(session):
    """Bug caught: a drag correction appended at the end of the grid, or dropped from the population."""
    ids = _add(session, 4)
    session.adopt([ids[2]])
    new = session.replace(ids[2], NewIndividual(_g(99), "drag", {"point": 1}, (ids[2],)))
    assert session.descendants == [ids[0], ids[1], new, ids[3]]
    assert session.population == [new]
    ind = session.individual(new)
    assert ind.parents == (ids[2],) and ind.operator == "drag" and ind.genome == _g(99)
    kind = session.history()[-1][1]
    assert kind == "drag"
    session.undo_step()
    assert session.descendants == ids and session.population == [ids[2]]


def test_replace_of_an_ancestor_adds_it_to_the_descendants(session):
    """Bug caught: correcting an individual reached through the lineage view lost the correction."""
    first = _add(session, 2)
    second = _add(session, 2, 10, parents=[first[0]])
    new = session.replace(first[0], NewIndividual(_g(5), "drag", {}, (first[0],)))
    assert session.descendants == second + [new]


def test_replace_checks_ids_and_commits_nothing_on_error(session):
    """Bug caught: a failed replace leaving a half-written action behind."""
    ids = _add(session, 2)
    before = (session.history(), session.count())
    with pytest.raises(EvolutionError, match="no individual 77"):
        session.replace(77, NewIndividual(_g(1), "drag", {}, ()))
    assert (session.history(), session.count()) == before
    assert session.descendants == ids
    assert np.isfinite(session.individual(ids[0]).genome.paths[0].T).all()
