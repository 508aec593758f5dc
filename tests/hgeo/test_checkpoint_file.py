"""hgeo.checkpoint_file.git_revision: the commit of the checkout that holds the hgeo package."""

import re
import subprocess
from pathlib import Path

import pytest

import hgeo
from hgeo.checkpoint_file import git_revision

CHECKOUT = Path(hgeo.__file__).resolve().parents[1]


@pytest.mark.skipif(not (CHECKOUT / '.git').exists(), reason='hgeo is not run from a git checkout')
def test_git_revision_is_the_checkouts_head():
    head = subprocess.run(['git', 'rev-parse', 'HEAD'], cwd=CHECKOUT, capture_output=True, text=True,
                          check=True).stdout.strip()
    found = git_revision()
    assert re.fullmatch(r'[0-9a-f]{40}(-dirty)?', found), found
    assert found.split('-')[0] == head
