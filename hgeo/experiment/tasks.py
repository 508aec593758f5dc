"""What an experiment table measures, by the model task of its rows (``model.task``): the OpenLane-V2
centerline metrics, the lane-segment ones (LaneSegNet's AP_ls, AP_ped, mAP, TOP_lsls) or the vector-map
ones (MapTR's AP_ped, AP_div, AP_boun, mAP)."""

from __future__ import annotations

#: the metrics a run of each task is scored on (the report's columns)
METRICS = {
    'centerline': ('DET_l', 'TOP_ll', 'DET_t', 'TOP_lt', 'OLS'),
    'lanesegment': ('AP_ls', 'AP_ped', 'mAP', 'TOP_lsls'),
    'vectormap': ('AP_ped', 'AP_div', 'AP_boun', 'mAP'),
}
#: the metrics of each task with a paired difference and a verdict
VERDICT_METRICS = {'centerline': ('DET_l', 'OLS'), 'lanesegment': ('AP_ls', 'mAP'), 'vectormap': ('mAP',)}


def task_of(config: dict) -> str:
    """The ``model.task`` of a flat run config (``centerline`` when unset)."""
    return str(config.get('model.task') or 'centerline')


def evaluate_run(task: str, ckpt, data, **kwargs) -> dict:
    """``hgeo eval``'s scoring of checkpoint ``ckpt`` for ``task``: ``hgeo.train.evaluate.evaluate`` or
    ``hgeo.train.segment_evaluate.evaluate_segments`` or ``hgeo.train.vector_evaluate.evaluate_vectors``
    (``kwargs``: split, drop_cams, out, progress)."""
    if task == 'vectormap':
        from hgeo.train.vector_evaluate import evaluate_vectors
        return evaluate_vectors(ckpt, data, **kwargs)
    if task == 'lanesegment':
        from hgeo.train.segment_evaluate import evaluate_segments
        return evaluate_segments(ckpt, data, **kwargs)
    from hgeo.train.evaluate import evaluate
    return evaluate(ckpt, data, **kwargs)
