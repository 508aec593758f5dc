"""`hgeo` command line. One function per subcommand; add new ones to `SUBCOMMANDS`.

Every error a user can cause (a missing or malformed file, a wrong value, a dataset without what
the command needs) ends the command with exit status 2 and one line on stderr,
`hgeo COMMAND: ...`, naming the file, key or value and what was expected; never a traceback.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from hgeo.cli_errors import OneLineParser, fail, positive_int

BENCHMARKS = ('centerline', 'lanesegment', 'vectormap')
EVAL_BENCHMARKS = ('centerline', 'lanesegment', 'vectormap')  # what a checkpoint can be scored on (model.task)


def _fail(command: str, message) -> int:
    """`hgeo COMMAND: message` as one line on stderr; the exit status 2."""
    return fail(f'hgeo {command}', message)


def _non_negative(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'expected a number of metres, got {text!r}') from None
    if not value >= 0 or value == float('inf'):
        raise argparse.ArgumentTypeError(f'expected a number of metres >= 0, got {text}')
    return value


def dataset_splits(data: str, subset: str = '') -> tuple[str, dict]:
    """(path, index) of the dataset's `data_dict_{subset}` index (`hgeo.dataformat.read_index`:
    the one subset present when `subset` is empty).

    Raises:
        ValueError: no dataset at `data`, or an unreadable index; one line naming the file.
    """
    from hgeo.dataformat import read_index

    if not os.path.isdir(data):
        raise ValueError(f'--data: no such directory {data}')
    index = read_index(data, subset)
    return str(index.path), index.splits


def choose_split(data: str, split: str | None, subset: str = '') -> str:
    """`split` when the dataset has it; with None, `val` when present, else the one split there is.

    Raises:
        ValueError: the split is missing, or None was given and several splits (none `val`) exist.
    """
    path, index = dataset_splits(data, subset)
    have = sorted(index)
    if split is not None:
        if split not in index:
            raise ValueError(f'--split {split}: not in {path} (it has {", ".join(have) or "no split"})')
        return split
    if 'val' in index:
        return 'val'
    if len(have) == 1:
        return have[0]
    raise ValueError(f'{path} has the splits {", ".join(have) or "(none)"}: pick one with --split')


def _rendered_problem(data: str, split: str, subset: str = '') -> str | None:
    """Why `split` of `data` cannot feed the model (no rendered images), or None."""
    _, index = dataset_splits(data, subset)
    for segment in sorted(index.get(split) or {}):
        seg_dir = os.path.join(data, split, segment)
        if not os.path.isdir(os.path.join(seg_dir, 'image')):
            return (f'{seg_dir} has no rendered images (image/): the dataset holds ground truth only; '
                    'generate it with rendering (no --no-render)')
    return None


def read_checkpoint(path: str, flag: str = '--ckpt') -> dict:
    """The checkpoint at `path` (given with the option `flag`).

    Raises:
        ValueError: no file there, or a file that is not an hgeo checkpoint (one line).
    """
    from hgeo.train.checkpoint import load_checkpoint

    if not os.path.isfile(path):
        raise ValueError(f'{flag}: no checkpoint at {path}')
    try:
        state = load_checkpoint(path)
    except ValueError as e:  # the loader's own one-line error (it names the file)
        raise ValueError(f'{flag}: {e}') from None
    except Exception as e:  # noqa: BLE001 - whatever else torch.load raises, the file is not a checkpoint
        head = ' '.join(str(e).split())[:200]
        raise ValueError(f'{flag}: {path} is not an hgeo checkpoint ({type(e).__name__}: {head})') from None
    missing = [k for k in ('model', 'config', 'step') if not isinstance(state, dict) or k not in state]
    if missing:
        raise ValueError(f'{flag}: {path} is not an hgeo checkpoint (no {missing[0]!r} entry)')
    return state


def _table(metrics: dict, title: str) -> str:
    width = max(len(k) for k in metrics)
    lines = [title, '-' * (width + 12)]
    lines += [f'{k:<{width}}  {v:>9.4f}' for k, v in metrics.items()]
    return '\n'.join(lines)


def add_score(sub) -> None:
    p = sub.add_parser('score', help='score a submission against OpenLane-V2 GT')
    p.add_argument('--gt', required=True, help='collected GT .pkl or dataset directory')
    p.add_argument('--pred', required=True, help='submission .pkl')
    p.add_argument('--benchmark', choices=BENCHMARKS, default='centerline')
    p.add_argument('--point-interval', type=positive_int, default=20,
                   help='centerline subsampling when --gt is a directory (default 20, as val/test)')
    p.add_argument('--split', default='auto',
                   help="GT split to score: a name (val, train, test), 'all', or 'auto' (default): "
                        'the split all submission tokens share, every split when they are mixed')
    p.add_argument('--subset', default='', help='with a dataset directory as --gt: the data_dict_{SUBSET} to '
                                                'score (needed where the directory holds several)')
    p.add_argument('--out', help='write the metrics as JSON here')
    p.set_defaults(func=score)


def score(args) -> int:
    from hgeo.metrics import (
        GroundTruthError,
        SubmissionError,
        evaluate_centerline,
        evaluate_lanesegment,
        evaluate_vectormap,
    )
    from hgeo.metrics.io import data_dict_of

    split = None if args.split == 'all' else args.split
    out_dir = os.path.dirname(os.path.abspath(args.out)) if args.out else None
    if out_dir and not os.path.isdir(out_dir):
        return _fail('score', f'cannot write {args.out}: no such directory {out_dir}')
    try:
        gt = args.gt
        if args.subset:
            if not os.path.isdir(gt):
                return _fail('score', f'--subset {args.subset} needs a dataset directory as --gt, got {gt}')
            gt = data_dict_of(gt, args.subset)
        if args.benchmark == 'centerline':
            metrics = evaluate_centerline(gt, args.pred, point_interval=args.point_interval, split=split,
                                          progress=True)
        elif args.benchmark == 'lanesegment':
            metrics = evaluate_lanesegment(gt, args.pred, split=split, progress=True)
        else:
            metrics = evaluate_vectormap(gt, args.pred, split=split, progress=True)
    except SubmissionError as e:
        print(f'hgeo score: malformed submission: {e}', file=sys.stderr)
        return 2
    except GroundTruthError as e:
        print(f'hgeo score: {e}', file=sys.stderr)
        return 2
    print(_table(metrics, f'OpenLane-V2 {args.benchmark}'))
    if args.out:
        try:
            from hgeo.dataformat import atomic_write_json
            atomic_write_json(args.out, metrics, indent=2, allow_nan=True)  # a reader never sees half a file
        except OSError as e:
            print(f'hgeo score: cannot write {args.out}: {e}', file=sys.stderr)
            return 2
    return 0


def add_train(sub) -> None:
    p = sub.add_parser('train', help='train HGeo-TopoMap on a simdata/OpenLane-V2 dataset')
    p.add_argument('--config', help='run config TOML (configs/tiny.toml, configs/base.toml); '
                                    'with --resume it defaults to the checkpoint\'s')
    p.add_argument('--data', required=True, help='dataset root (the OpenLane-V2 DATA folder)')
    p.add_argument('--out', required=True, help='run directory (last.pt, metrics.jsonl, config.json)')
    p.add_argument('--resume', action='store_true', help='continue exactly from RUN/last.pt')
    p.add_argument('--steps', type=positive_int, help='override train.steps (a positive integer)')
    p.add_argument('--set', action='append', default=[], metavar='KEY=VALUE',
                   help='override a key of the config, the value written as TOML (train.lr=1e-3, '
                        'model.gal.enabled=true, data.prior.source="noisy"); repeatable, checked like the file')
    p.add_argument('--init-from', metavar='CKPT', help='start a new run from the weights of another run\'s '
                   'checkpoint (e.g. pretrained on synthetic data) where names and shapes match; the skipped '
                   'ones (another camera count, head size) are listed')
    p.add_argument('--no-progress', action='store_true', help='no tqdm bar')
    p.set_defaults(func=train)


def train(args) -> int:
    from hgeo.config import ConfigError
    from hgeo.train.config import Config
    from hgeo.train.errors import TrainingError
    from hgeo.train.loop import train as run
    from simdata.tomlconfig import override, parse_assignments, unflatten

    try:
        sets = parse_assignments(args.set)
        if args.config:
            cfg = Config.load(args.config, sets)
        elif args.resume:
            ckpt = os.path.join(args.out, 'last.pt')
            if not os.path.exists(ckpt):
                return _fail('train', f'--resume: no checkpoint at {ckpt}')
            flat = read_checkpoint(ckpt, '--resume')['config']
            cfg = Config.from_dict(override(unflatten(flat), sets), f'{ckpt} config' + (' --set' if sets else ''))
        else:
            return _fail('train', '--config is required (unless --resume)')
        if args.steps is not None:
            cfg = cfg.replace_train(steps=args.steps)
        choose_split(args.data, 'train', cfg.data.subset)
        problem = _rendered_problem(args.data, 'train', cfg.data.subset)
        if problem:
            return _fail('train', problem)
        if args.init_from:
            read_checkpoint(args.init_from, '--init-from')
        result = run(cfg, args.data, args.out, resume=args.resume, progress=not args.no_progress,
                     init_from=args.init_from)
    except (ConfigError, TrainingError, ValueError) as e:
        return _fail('train', e)
    except KeyboardInterrupt:
        return _fail('train', 'interrupted')
    if int(os.environ.get('RANK', '0')) == 0:  # one line per run under torchrun, not one per rank
        print(f'hgeo train: step {result["step"]}, loss {result["loss"]:.4f}, '
              f'{result["seconds"]:.1f} s -> {result["checkpoint"]}')
    return 0


def add_eval(sub) -> None:
    p = sub.add_parser('eval', help='score a checkpoint on a split (OpenLane-V2 centerline or lane-segment metrics, or vector-map AP)')
    p.add_argument('--ckpt', required=True, help='checkpoint (RUN/last.pt)')
    p.add_argument('--data', required=True, help='dataset root')
    p.add_argument('--split', default=None, help='split to score (default: val, or the one split the dataset has)')
    p.add_argument('--drop-cams', default='', help='comma-separated cameras whose images are zeroed, '
                                                  'e.g. CAM_BACK_LEFT,CAM_BACK_RIGHT')
    p.add_argument('--score-threshold', type=float, default=0.0, help='drop predictions below this confidence')
    p.add_argument('--point-interval', type=positive_int, default=20,
                   help='GT centerline subsampling of full-resolution collections (default 20: 11 points)')
    p.add_argument('--batch-size', type=positive_int, default=1)
    p.add_argument('--subset', default='', help='the data_dict_{SUBSET} index to read (default: the run\'s '
                                                'data.subset, else the one subset whose index the folder holds)')
    p.add_argument('--benchmark', choices=EVAL_BENCHMARKS, default=None,
                   help="centerline, lanesegment or vectormap (default: the checkpoint's model.task)")
    p.add_argument('--out', help='metrics JSON (the submission .pkl is written next to it)')
    p.set_defaults(func=eval_)


def eval_(args) -> int:
    from hgeo.config import ConfigError
    from hgeo.dataformat import split_cameras
    from hgeo.metrics import GroundTruthError
    from hgeo.train.evaluate import EvaluationError, evaluate, parse_cams

    try:
        subset = args.subset or _checkpoint_subset(args.ckpt)
        split = choose_split(args.data, args.split, subset)
        if args.drop_cams:
            parse_cams(args.drop_cams, split_cameras(args.data, split, subset))
        task = str(read_checkpoint(args.ckpt)['config'].get('model.task') or 'centerline')
        benchmark = args.benchmark or task
        if benchmark != task:
            return _fail('eval', f'--benchmark {benchmark}: {args.ckpt} is a {task} model (model.task)')
        problem = _rendered_problem(args.data, split, subset)
        if problem:
            return _fail('eval', problem)
        if benchmark == 'vectormap':
            from hgeo.train.vector_evaluate import evaluate_vectors
            metrics = evaluate_vectors(args.ckpt, args.data, split=split, drop_cams=args.drop_cams, out=args.out,
                                       score_threshold=args.score_threshold, subset=subset)
        elif benchmark == 'lanesegment':
            from hgeo.train.segment_evaluate import evaluate_segments
            metrics = evaluate_segments(args.ckpt, args.data, split=split, drop_cams=args.drop_cams, out=args.out,
                                        batch_size=args.batch_size, score_threshold=args.score_threshold,
                                        subset=subset)
        else:
            metrics = evaluate(args.ckpt, args.data, split=split, drop_cams=args.drop_cams, out=args.out,
                               batch_size=args.batch_size, score_threshold=args.score_threshold,
                               point_interval=args.point_interval, subset=subset)
    except (EvaluationError, ConfigError, GroundTruthError, OSError, ValueError) as e:
        return _fail('eval', e)
    scores = {k: v for k, v in metrics.items() if isinstance(v, float)}
    title = f'{"vector map" if benchmark == "vectormap" else "OpenLane-V2 " + benchmark}, {split} ({metrics["frames"]} frames, step {metrics["step"]})'
    if metrics['drop_cams']:
        title += f', dropped {",".join(metrics["drop_cams"])}'
    print(_table(scores, title))
    return 0


def _fraction(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'expected a confidence in [0, 1], got {text!r}') from None
    if not 0 <= value <= 1:
        raise argparse.ArgumentTypeError(f'expected a confidence in [0, 1], got {text}')
    return value


def add_diagnose(sub) -> None:
    p = sub.add_parser('diagnose', help='where centerline DET_l is lost: localisation, scoring, duplicates, '
                                        'decoder layers (a diagnostic, not an OpenLane-V2 metric)')
    p.add_argument('--ckpt', required=True, help='checkpoint (RUN/last.pt)')
    p.add_argument('--data', required=True, help='dataset root')
    p.add_argument('--split', default=None, help='split to run (default: val, or the one split the dataset has)')
    p.add_argument('--compare-ckpt', metavar='CKPT', help='a second checkpoint: report how many queries change '
                                                          'the GT lane they are matched to')
    p.add_argument('--score-threshold', type=_fraction, default=0.3,
                   help='duplicates count only predictions scored above this confidence (default 0.3)')
    p.add_argument('--batch-size', type=positive_int, default=1)
    p.add_argument('--subset', default='', help='the data_dict_{SUBSET} index to read (default: the run\'s '
                                                'data.subset, else the one subset whose index the folder holds)')
    p.add_argument('--out', required=True, help='folder for diagnostic.json and diagnostic.png')
    p.set_defaults(func=diagnose)


def diagnose(args) -> int:
    from hgeo import diagnostics
    from hgeo.config import ConfigError
    from hgeo.metrics import GroundTruthError, SubmissionError
    from hgeo.train.evaluate import EvaluationError

    try:
        subset = args.subset or _checkpoint_subset(args.ckpt)
        split = choose_split(args.data, args.split, subset)
        read_checkpoint(args.ckpt)
        if args.compare_ckpt:
            read_checkpoint(args.compare_ckpt, '--compare-ckpt')
        problem = _rendered_problem(args.data, split, subset)
        if problem:
            return _fail('diagnose', problem)
        report = diagnostics.diagnose(args.ckpt, args.data, split, compare_ckpt=args.compare_ckpt,
                                      score_threshold=args.score_threshold, batch_size=args.batch_size,
                                      subset=subset, progress=True)
        json_path, png_path = diagnostics.write(report, args.out)
    except (EvaluationError, ConfigError, GroundTruthError, SubmissionError, OSError, ValueError) as e:
        return _fail('diagnose', e)
    loc, sc, dup = report['localisation'], report['scoring'], report['duplicates']
    lines = {f'recall@{k}': v for k, v in loc['recall'].items()}
    lines |= {'median min Frechet (m)': loc['median_min_frechet_m'], 'DET_l': sc['DET_l'],
              'DET_l oracle scores': sc['DET_l_oracle_scores'], 'loss from scoring': sc['loss_from_scoring'],
              'DET_l from recall 0': sc['DET_l_recall0'], 'DET_l beyond recall 0': sc['DET_l_beyond_recall0'],
              'duplicates / frame': dup['per_frame_mean']}
    lines |= {f'layer {r["layer"]} point error (m)': r['mean_point_error_m'] for r in report['layers']}
    if report['match_stability']:
        lines['queries changing GT'] = report['match_stability']['fraction_changed']
    print(_table(lines, f'diagnostic, {split} ({report["frames"]} frames, step {report["step"]}); '
                        'not an OpenLane-V2 metric'))
    fam = report['by_family']
    if len(fam) > 1:
        print(f"{'family':<14}{'frames':>7}{'GT lanes':>10}{'recall@3m':>11}{'median (m)':>12}{'DET_l':>8}")
        for name, r in fam.items():
            print(f"{name:<14}{r['frames']:>7}{r['gt_lanes']:>10}{r['recall_3m']:>11.4f}"
                  f"{r['median_min_frechet_m']:>12.2f}{r['DET_l']:>8.4f}")
    print(f'hgeo diagnose: -> {json_path}, {png_path}')
    return 0


def _checkpoint_subset(path: str) -> str:
    """The `data.subset` a run was trained on ('' when unset or the checkpoint is unreadable: the
    checkpoint's own errors come later, after the dataset's)."""
    try:
        return str(read_checkpoint(path)['config'].get('data.subset') or '')
    except (ValueError, AttributeError, TypeError):
        return ''


def add_summary(sub) -> None:
    p = sub.add_parser('summary', help='print a config and the model\'s parameter counts')
    p.add_argument('--config', required=True)
    p.set_defaults(func=summary)


def summary(args) -> int:
    from hgeo.config import ConfigError
    from hgeo.train.config import Config

    try:
        cfg = Config.load(args.config)
    except ConfigError as e:
        return _fail('summary', e)
    from hgeo.models import TopoModel
    from hgeo.models.summary import parameter_counts

    try:
        counts = parameter_counts(TopoModel(cfg.model))
    except (ValueError, TypeError, AssertionError, RuntimeError) as e:  # e.g. a negative size in the config
        return _fail('summary', f'{args.config}: cannot build the model: {e}')
    print(f'config {args.config}')
    for k, v in cfg.flat().items():
        print(f'  {k} = {v!r}')
    width = max(len(k) for k in counts)
    print('parameters')
    for k, v in counts.items():
        print(f'  {k:<{width}}  {v:>12,}')
    return 0


def add_oracle(sub) -> None:
    p = sub.add_parser('oracle', help='write the ground truth as a submission (a check of the evaluation pipeline)')
    p.add_argument('--data', required=True, help='dataset folder (simdata generate --out) or collected GT .pkl')
    p.add_argument('--out', required=True, help='submission .pkl to write')
    p.add_argument('--benchmark', choices=BENCHMARKS, default='centerline')
    p.add_argument('--noise', type=_non_negative, default=0.0, metavar='M',
                   help='move every lane, line and area M metres along the ego y axis (default 0: scores 1.0; '
                        'centerline DET_l falls to 2/3 for 1 < M < 2, 1/3 for 2 < M < 3, 0 above 3)')
    p.add_argument('--split', default=None, help='only this split (default: every split)')
    p.add_argument('--point-interval', type=positive_int, default=20,
                   help='centerline subsampling when --data is a folder (default 20, as hgeo score)')
    p.set_defaults(func=oracle)


def oracle(args) -> int:
    import pickle

    from hgeo.metrics import GroundTruthError
    from hgeo.metrics.oracle import oracle_submission

    try:
        if os.path.isdir(args.data) and args.split is not None:
            choose_split(args.data, args.split)
        elif not os.path.exists(args.data):
            return _fail('oracle', f'--data: no such dataset folder or file {args.data}')
        sub = oracle_submission(args.data, args.benchmark, shift=args.noise, point_interval=args.point_interval,
                                split=args.split)
    except (GroundTruthError, ValueError) as e:
        return _fail('oracle', e)
    try:
        from hgeo.dataformat import atomic_write
        atomic_write(args.out, pickle.dumps(sub))
    except OSError as e:
        return _fail('oracle', f'cannot write {args.out}: {e}')
    frames = len(sub['results'])
    print(f'hgeo oracle: {frames} frames, {args.benchmark}, noise {args.noise:g} m -> {args.out}')
    return 0


def add_prior(sub) -> None:
    from hgeo.data.config import PRIOR_SOURCES, PriorConfig

    p = sub.add_parser("prior", help="cache IPM road-structure priors of a dataset and score them vs the BEV raster")
    p.add_argument("dir", type=Path, help="dataset folder (simdata generate --out)")
    p.add_argument("--out", type=Path, default=None, help="folder for prior_iou.json and prior_compare.png "
                                                          "(default DIR/prior_report)")
    p.add_argument("--split", action="append", default=None, help="split(s) to process (default: all)")
    p.add_argument("--source", choices=PRIOR_SOURCES, default="noisy",
                   help="prior source, as data.prior.source (default noisy; none: zeros, needs no rendering)")
    p.add_argument("--target-miou", type=float, default=PriorConfig.target_miou)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--classes", default=",".join(PriorConfig.classes), help="comma-separated categories")
    p.add_argument("--z0", type=float, default=0.0)
    p.add_argument("--segmenter", default="", help="--source learned: segmenter checkpoint (hgeo segmenter train's "
                                                  "SEG/last.pt)")
    p.add_argument("--subset", default="", help="the data_dict_{SUBSET} index to read (default: the one subset "
                                                "whose index the folder holds)")
    p.add_argument("--no-cache", action="store_true", help="score only, write no prior/*.npz")
    p.set_defaults(func=run_prior)


def run_prior(args: argparse.Namespace) -> int:
    from hgeo.data.config import DataConfig, PriorConfig
    from hgeo.prior_score import compute, unrendered

    try:
        cfg = DataConfig(z0=args.z0, subset=args.subset,
                         prior=PriorConfig(source=args.source, target_miou=args.target_miou, seed=args.seed,
                                           classes=tuple(args.classes.split(",")), segmenter=args.segmenter))
        if cfg.prior.source == "learned":
            from hgeo.segmenter.predict import Segmenter
            Segmenter.load(cfg.prior.segmenter)  # a missing or foreign checkpoint: one line, before any work
    except (ValueError, OSError) as e:
        print(f"hgeo prior: {' '.join(str(e).split())}", file=sys.stderr)
        return 2
    problem = unrendered(args.dir, args.split, cfg.prior.source, cfg.subset)
    if problem:
        print(f"hgeo prior: {problem}", file=sys.stderr)
        return 2
    out = args.out or args.dir / "prior_report"
    print(f"hgeo prior: {args.dir} source={cfg.prior.source}")
    try:
        res = compute(args.dir, cfg, args.split, out, write_cache=not args.no_cache)
    except (OSError, ValueError, KeyError) as e:
        print(f"hgeo prior: {' '.join(str(e).split()) or type(e).__name__}", file=sys.stderr)
        return 2
    if not res["scored_frames"]:
        print(f"{res['frames']} frames cached; none has a reference raster (bev/ or info/*-ls.json) to score "
              f"against; wrote {out}/prior_iou.json")
        return 0
    print(f"{res['frames']} frames; wrote {out}/prior_iou.json, {out}/prior_compare.png")
    return 0


def add_segmenter(sub) -> None:
    from hgeo.segmenter.cli import add_segmenter as add

    add(sub)


def add_experiment(sub) -> None:
    from hgeo.experiment.cli import add_experiment as add

    add(sub)


def add_sweep(sub) -> None:
    from hgeo.sweep.cli import add_sweep as add

    add(sub)


SUBCOMMANDS = (add_score, add_train, add_eval, add_diagnose, add_summary, add_prior, add_oracle, add_segmenter,
               add_experiment, add_sweep)


def build_parser() -> argparse.ArgumentParser:
    parser = OneLineParser(prog='hgeo', description='HGeo-TopoMap tools')
    sub = parser.add_subparsers(dest='command', required=True)
    for add in SUBCOMMANDS:
        add(sub)
    return parser


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    return args.func(args)


if __name__ == '__main__':
    raise SystemExit(main())
