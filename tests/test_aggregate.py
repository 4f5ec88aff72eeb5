"""Median / MAD aggregation, with every number worked out by hand in the comments."""

import pytest

from vlmnav.scoring.aggregate import AggregationError, aggregate, belief_matrix


def _by_label(scores):
    return {s.label: s for s in scores}


def test_odd_number_of_samples():
    samples = [
        {"A": 0.6, "B": 0.3, "C": 0.1},
        {"A": 0.2, "B": 0.2, "C": 0.6},
        {"A": 0.5, "B": 0.5, "C": 0.0},
    ]
    s = _by_label(aggregate(samples, ["A", "B", "C"]))
    # medians: A sorted .2 .5 .6 -> .5; B .2 .3 .5 -> .3; C 0 .1 .6 -> .1 ; sum .9
    assert [s[k].median for k in "ABC"] == pytest.approx([0.5, 0.3, 0.1])
    assert [s[k].belief for k in "ABC"] == pytest.approx([0.5 / 0.9, 0.3 / 0.9, 0.1 / 0.9])
    # MAD A: |.6-.5| .1, |.2-.5| .3, |.5-.5| 0 -> .1 ; B: 0, .1, .2 -> .1 ; C: 0, .5, .1 -> .1
    assert [s[k].mad for k in "ABC"] == pytest.approx([0.1, 0.1, 0.1])
    assert s["A"].samples == [0.6, 0.2, 0.5]


def test_even_number_of_samples_uses_mean_of_middle_two():
    samples = [
        {"A": 0.7, "B": 0.3, "C": 0.0},
        {"A": 0.1, "B": 0.1, "C": 0.8},
        {"A": 0.4, "B": 0.4, "C": 0.2},
        {"A": 0.5, "B": 0.1, "C": 0.4},
    ]
    s = _by_label(aggregate(samples, ["A", "B", "C"]))
    # medians: A .1 .4 .5 .7 -> (.4+.5)/2 = .45; B .1 .1 .3 .4 -> .2; C 0 .2 .4 .8 -> .3 ; sum .95
    assert [s[k].median for k in "ABC"] == pytest.approx([0.45, 0.2, 0.3])
    assert [s[k].belief for k in "ABC"] == pytest.approx([0.45 / 0.95, 0.2 / 0.95, 0.3 / 0.95])
    # MAD A: .25 .35 .05 .05 -> sorted .05 .05 .25 .35 -> (.05+.25)/2 = .15
    #     B: .1 .1 .2 .1 -> .1 ; C: .3 .5 .1 .1 -> sorted .1 .1 .3 .5 -> .2
    assert [s[k].mad for k in "ABC"] == pytest.approx([0.15, 0.1, 0.2])


def test_normalisation_divides_by_the_sum_over_candidates_not_samples():
    # two samples: medians .5 and .25 (sum .75); the paper's typo (divide by n = 2)
    # would give .25 and .125
    samples = [{"A": 0.5, "B": 0.5}, {"A": 0.5, "B": 0.0}]
    s = _by_label(aggregate(samples, ["A", "B"]))
    assert s["A"].belief == pytest.approx(2 / 3) and s["B"].belief == pytest.approx(1 / 3)
    assert sum(x.belief for x in s.values()) == pytest.approx(1.0)


def test_single_sample_has_zero_mad_and_keeps_its_beliefs():
    s = _by_label(aggregate([{"A": 0.25, "B": 0.75}], ["A", "B"]))
    assert (s["A"].belief, s["B"].belief, s["A"].mad, s["B"].mad) == (0.25, 0.75, 0.0, 0.0)


def test_result_follows_label_order():
    assert [c.label for c in aggregate([{"A": 0.5, "B": 0.5}], ["B", "A"])] == ["B", "A"]


def test_all_zero_medians_is_an_error():
    # each sample backs another candidate: every median is 0, nothing to normalise
    samples = [{"A": 1.0, "B": 0.0, "C": 0.0}, {"A": 0.0, "B": 1.0, "C": 0.0}, {"A": 0.0, "B": 0.0, "C": 1.0}]
    with pytest.raises(AggregationError, match="every median belief is zero"):
        aggregate(samples, ["A", "B", "C"])


@pytest.mark.parametrize(
    "samples, labels, match",
    [
        ([], ["A"], "no samples"),
        ([{"A": 1.0}], [], "no candidate labels"),
        ([{"A": 1.0}], ["A", "B"], "sample 0 has no belief for B"),
        ([{"A": float("nan")}], ["A"], "finite and non-negative"),
        ([{"A": -0.1, "B": 1.1}], ["A", "B"], "finite and non-negative"),
    ],
)
def test_bad_samples_are_named(samples, labels, match):
    with pytest.raises(AggregationError, match=match):
        belief_matrix(samples, labels)
