"""Median and MAD aggregation of the VLM's samples (paper, section III-E).

For candidate i and sample j with belief p_ij (each sample renormalised to sum
to 1 beforehand):

* ``b_i = median_j p_ij``, the robust central belief;
* ``b_hat_i = b_i / sum_l b_l``, normalised over the candidates (the paper's
  equation writes n, the number of samples, by mistake: the medians of
  normalised samples need not sum to 1, and dividing by n would not fix it);
* ``MAD_i = median_j |p_ij - b_i|``, the disagreement between samples.

Medians are numpy's: the mean of the two middle values for an even n.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from vlmnav.errors import VlmnavError
from vlmnav.scoring.base import CandidateScore


class AggregationError(VlmnavError, ValueError):
    """The samples cannot be aggregated (none, labels missing, or every median zero)."""


def belief_matrix(samples: Sequence[Mapping[str, float]], labels: Sequence[str]) -> np.ndarray:
    """Samples as an ``(n_samples, n_labels)`` array in the order of ``labels``.

    >>> belief_matrix([{"A": 0.25, "B": 0.75}], ["B", "A"])
    array([[0.75, 0.25]])
    """
    if not samples:
        raise AggregationError("no samples to aggregate")
    if not labels:
        raise AggregationError("no candidate labels to aggregate over")
    rows = []
    for j, sample in enumerate(samples):
        missing = [label for label in labels if label not in sample]
        if missing:
            raise AggregationError(f"sample {j} has no belief for {', '.join(missing)}")
        rows.append([float(sample[label]) for label in labels])
    p = np.asarray(rows, dtype=float)
    if not np.all(np.isfinite(p)) or np.any(p < 0):
        raise AggregationError("beliefs must be finite and non-negative")
    return p


def aggregate(samples: Sequence[Mapping[str, float]], labels: Sequence[str]) -> list[CandidateScore]:
    """Median belief, normalised median and MAD per candidate.

    Parameters
    ----------
    samples
        One ``{label: belief}`` mapping per successful sample, each covering every label.
    labels
        The candidates, in the order of the result.

    Returns
    -------
    list of CandidateScore
        ``belief`` = b_hat, ``median`` = b, ``mad`` = MAD, ``samples`` = the p_ij.

    Raises
    ------
    AggregationError
        With no samples, a sample lacking a label, or when every median is zero
        (nothing to normalise: the samples agree on nothing).

    Examples
    --------
    Three samples over two candidates: medians 0.6 and 0.3 (sum 0.9), so the
    normalised beliefs are 2/3 and 1/3; MADs: median(|0.6-0.6|, |0.7-0.6|,
    |0.2-0.6|) = 0.1 and median(|0.4-0.3|, |0.3-0.3|, |0.3-0.3|) = 0.

    >>> s = [{"C1": 0.6, "C2": 0.4}, {"C1": 0.7, "C2": 0.3}, {"C1": 0.2, "C2": 0.3}]
    >>> [(c.label, round(c.belief, 4), round(c.median, 4), round(c.mad, 4)) for c in aggregate(s, ["C1", "C2"])]
    [('C1', 0.6667, 0.6, 0.1), ('C2', 0.3333, 0.3, 0.0)]
    """
    labels = list(labels)
    p = belief_matrix(samples, labels)
    median = np.median(p, axis=0)
    total = float(median.sum())
    if not total > 0:
        raise AggregationError(f"every median belief is zero over {p.shape[0]} samples")
    normalised = median / total
    mad = np.median(np.abs(p - median), axis=0)
    return [
        CandidateScore(
            label=label,
            belief=float(normalised[i]),
            mad=float(mad[i]),
            median=float(median[i]),
            samples=[float(v) for v in p[:, i]],
        )
        for i, label in enumerate(labels)
    ]
