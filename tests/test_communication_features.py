"""Tables 4.2 and 5.2 are written from the algorithms' declared communication, and the
committed file is what the code writes now."""

from experiments import communication_features as features
from marljax import algorithms


def test_the_committed_tables_are_those_the_code_writes():
    assert features.OUT.read_text() == features.features(), "run: python -m experiments.communication_features"


def test_every_thesis_algorithm_declares_how_it_communicates():
    for name in set(features.TABLE_4_2) | set(features.TABLE_5_2):
        if name != "ddpg":
            assert algorithms.get(name).communication.aggregation, name
    assert algorithms.ALGORITHMS["ddpg"].communication == algorithms.Communication()
    # The two ways of weighing messages the tables tell apart: hard selection targets, soft does not.
    assert algorithms.ALGORITHMS["when2com"].communication.targeted
    assert not algorithms.ALGORITHMS["tarmac"].communication.targeted
    assert algorithms.ALGORITHMS["tarmac"].communication.delayed
