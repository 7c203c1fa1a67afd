"""Skill library: persistence, atomic writes, validation of stored files (hash, pickle, NaN, shapes)."""
import io
import os

import numpy as np
import pytest
import yaml

from skillblend_lfd.dmp import fit_dmp
from skillblend_lfd.gmm import fit_gmm
from skillblend_lfd.skill_library import SkillError, SkillLibrary, check_name, load_skill
from skillblend_lfd.skills import GMRSkill, JointDMPSkill


def dmp_model():
    t = np.linspace(0, 2, 401)
    y = np.column_stack([np.sin(t + i) for i in range(6)])
    return JointDMPSkill(fit_dmp(t, y))


def gmr_model():
    rng = np.random.default_rng(0)
    s = np.tile(np.linspace(0, 1, 200), 5)
    X = np.column_stack([s] + [np.sin(s * 3 + i) + 0.01 * rng.normal(size=s.size) for i in range(6)])
    return GMRSkill(fit_gmm(X, 4), 2.0, 0.01)


def test_skills_persist_with_both_methods(tmp_path):
    lib = SkillLibrary(tmp_path)
    lib.put('up', 'dmp', 'joint', dmp_model(), {'n_demos': 3, 'duration': 2.0, 'demos': ['a', 'b', 'c']})
    lib.put('up', 'gmr', 'joint', gmr_model(), {'n_demos': 2, 'duration': 2.0, 'demos': ['a', 'd']})
    meta = yaml.safe_load((tmp_path / 'up' / 'skill.yaml').read_text())
    assert meta['format_version'] == 1 and set(meta['methods']) == {'dmp', 'gmr'}
    again = SkillLibrary(tmp_path)
    assert again.errors == []
    skill = again.get('up')
    assert skill.methods == ['dmp', 'gmr'] and skill.info()['n_demos'] == 4
    assert np.array_equal(skill.models['dmp'].generate().q, lib.get('up').models['dmp'].generate().q)
    a, b = skill.models['gmr'].generate(), lib.get('up').models['gmr'].generate()
    assert np.array_equal(a.q, b.q) and np.array_equal(a.cov, b.cov)
    assert not [p for p in (tmp_path / 'up').iterdir() if p.name.endswith('.tmp')]


def test_other_space_under_same_name_is_refused(tmp_path):
    lib = SkillLibrary(tmp_path)
    lib.put('up', 'dmp', 'joint', dmp_model(), {})
    with pytest.raises(SkillError, match='joint-space'):
        lib.put('up', 'gmr', 'cartesian', gmr_model(), {})


def test_failed_write_leaves_the_old_skill_intact(tmp_path, monkeypatch):
    lib = SkillLibrary(tmp_path)
    lib.put('up', 'dmp', 'joint', dmp_model(), {'n_demos': 1})
    before = {p.name: p.read_bytes() for p in (tmp_path / 'up').iterdir()}

    def failing_replace(src, dst):
        raise OSError('disk full')

    monkeypatch.setattr(os, 'replace', failing_replace)
    with pytest.raises(OSError, match='disk full'):
        lib.put('up', 'gmr', 'joint', gmr_model(), {})
    monkeypatch.undo()
    after = {p.name: p.read_bytes() for p in (tmp_path / 'up').iterdir()}
    assert after == before                       # no temp files left, nothing half-written
    assert SkillLibrary(tmp_path).get('up').methods == ['dmp']


def test_corrupt_npz_is_reported_and_skipped(tmp_path):
    lib = SkillLibrary(tmp_path)
    lib.put('good', 'dmp', 'joint', dmp_model(), {})
    lib.put('bad', 'dmp', 'joint', dmp_model(), {})
    path = tmp_path / 'bad' / 'dmp.npz'
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0xFF
    path.write_bytes(bytes(data))
    again = SkillLibrary(tmp_path)
    assert list(again.skills) == ['good']
    assert len(again.errors) == 1 and 'SHA-256' in again.errors[0]


def _store(tmp_path, arrays):
    """Replace dmp.npz with ``arrays`` and fix up the hash, so only content validation can reject it."""
    import hashlib
    lib = SkillLibrary(tmp_path)
    lib.put('s', 'dmp', 'joint', dmp_model(), {})
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    (tmp_path / 's' / 'dmp.npz').write_bytes(buf.getvalue())
    meta = yaml.safe_load((tmp_path / 's' / 'skill.yaml').read_text())
    meta['methods']['dmp']['sha256'] = hashlib.sha256(buf.getvalue()).hexdigest()
    (tmp_path / 's' / 'skill.yaml').write_text(yaml.safe_dump(meta))


@pytest.mark.parametrize('change, match', [
    (lambda a: a.update(weights=np.array([[object()]], dtype=object)), 'allow_pickle'),
    (lambda a: a['weights'].__setitem__((0, 0), np.nan), 'NaN'),
    (lambda a: a.update(goal=np.zeros(3)), 'goal'),
    (lambda a: a.pop('scale'), 'scale'),
])
def test_invalid_npz_contents_are_rejected(tmp_path, change, match):
    arrays = dmp_model().to_arrays()
    arrays = {k: np.array(v) for k, v in arrays.items()}
    change(arrays)
    _store(tmp_path, arrays)
    with pytest.raises(SkillError, match=match):
        load_skill(tmp_path / 's')


def test_wrong_format_version_is_rejected(tmp_path):
    SkillLibrary(tmp_path).put('s', 'dmp', 'joint', dmp_model(), {})
    meta = yaml.safe_load((tmp_path / 's' / 'skill.yaml').read_text())
    meta['format_version'] = 99
    (tmp_path / 's' / 'skill.yaml').write_text(yaml.safe_dump(meta))
    with pytest.raises(SkillError, match='format_version'):
        load_skill(tmp_path / 's')


@pytest.mark.parametrize('name', ['', '../x', 'a/b', '.hidden', 'x' * 80, 'a b'])
def test_invalid_names(name):
    with pytest.raises(SkillError):
        check_name(name)
