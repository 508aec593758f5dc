"""OpenLane-V2 metrics (v2.1 devkit semantics), vectorized: centerline, lane-segment and vector-map."""

from .centerline import evaluate_centerline
from .io import GroundTruthError, load_ground_truth, load_submission
from .lanesegment import evaluate_lanesegment
from .validation import SubmissionError, check_submission
from .vectormap import evaluate_vectormap

__all__ = [
    'GroundTruthError',
    'SubmissionError',
    'check_submission',
    'evaluate_centerline',
    'evaluate_lanesegment',
    'evaluate_vectormap',
    'load_ground_truth',
    'load_submission',
]
