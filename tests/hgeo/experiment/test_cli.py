"""`hgeo experiment` user errors: one line on stderr naming the file, key or option, exit status 2."""

import pytest

from hgeo.cli import main

ERRORS = [
    (['run', '--protocol', 'nope', '--table', 'core'], 'nope.toml: no such config file'),
    (['run', '--protocol', 'smoke', '--table', 'nope'], 'no table experiment.tables.nope (tables: core, missing_views)'),
    (['run', '--protocol', 'smoke', '--table', 'core', '--data', '{tmp}'], 'holds no prepared experiment data'),
    (['run', '--protocol', 'smoke', '--table', 'core', '--rows', 'zzz', '--data', '{tmp}'], "--rows: 'zzz' is not a row"),
    (['check', '--protocol', 'smoke', '--table', 'core', '--against', '{tmp}/none.json'], '--against: no such file'),
    (['report', '--protocol', 'smoke', '--table', 'core', '--runs', '{tmp}'], 'no finished run of table core'),
    (['run', '--protocol', 'smoke', '--table', 'core', '--seeds', '0'], '--seeds: expected a positive integer'),
]


def _exit_status(argv) -> int:
    try:
        return main(argv)
    except SystemExit as e:  # argparse's usage errors
        return e.code


@pytest.mark.parametrize('argv, match', ERRORS)
def test_errors_are_one_line(argv, match, tmp_path, capsys):
    argv = [a.replace('{tmp}', str(tmp_path)) for a in argv]
    rc = _exit_status(['experiment', *argv])
    err = capsys.readouterr().err
    assert rc == 2 and match in err and err.count('\n') == 1, err
    assert err.startswith('hgeo experiment')
