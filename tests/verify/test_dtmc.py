"""The DTMC type: validation messages, reachability, PRISM explicit and language files."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

from ltlsafe.errors import LtlsafeError
from ltlsafe.verify import DTMC, check
from ltlsafe.verify.model import prism_io
from ltlsafe.verify.model.dtmc import DTMCError


def chain(initial=(1.0, 0.0, 0.0, 0.0)) -> DTMC:
    # 0 -> {1, 2}, 1 -> {1, 3}, 2 -> 3, 3 absorbing ("done")
    matrix = np.array(
        [[0, 0.25, 0.75, 0], [0, 0.5, 0, 0.5], [0, 0, 0, 1], [0, 0, 0, 1]], dtype=float
    )
    return DTMC(
        sp.csr_array(matrix),
        np.array(initial),
        {"done": np.array([0, 0, 0, 1], bool), "odd": np.array([0, 1, 0, 1], bool)},
        {"steps": np.array([1.0, 1, 1, 0]), "cost": np.array([0.5, 0, 2, 0])},
    )


def test_basic_facts():
    d = chain()
    assert d.n_states == 4
    assert d.n_transitions == 6
    assert d.initial_states.tolist() == [0]
    s = d.summary()
    assert s["states"] == 4 and s["labels"] == {"done": 1, "odd": 2}
    assert s["rewards"] == ["cost", "steps"]


def test_duplicates_summed_and_zeros_dropped():
    rows, cols, vals = [0, 0, 0, 1], [1, 1, 0, 1], [0.5, 0.5, 0.0, 1.0]
    d = DTMC(sp.coo_array((vals, (rows, cols)), shape=(2, 2)), [1, 0])
    assert d.n_transitions == 2
    assert d.transitions[0, 1] == 1.0


@pytest.mark.parametrize(
    ("matrix", "initial", "rewards", "message"),
    [
        ([[0.5, 0.4], [0, 1]], [1, 0], {}, "row 0 (state 0) sums to 0.9"),
        ([[1, 0], [0, 0]], [1, 0], {}, "state 1 has no successor"),
        ([[1.5, -0.5], [0, 1]], [1, 0], {}, "negative transition probability"),
        ([[1, 0], [0, 1]], [0.5, 0.4], {}, "initial distribution sums to 0.9"),
        ([[1, 0], [0, 1]], [1.5, -0.5], {}, "invalid probability -0.5 at state 1"),
        ([[1, 0], [0, 1]], [1, 0, 0], {}, "initial must have shape (2,)"),
        ([[1, 0], [0, 1]], [1, 0], {"steps": [1, -2]}, "reward 'steps' of state 1 is -2.0"),
        ([[1, 0], [0, 1]], [1, 0], {"steps": [1, np.inf]}, "finite and non-negative"),
        ([[1, 0], [0, 1]], [1, 0], {"bad name": [1, 1]}, "invalid reward name 'bad name'"),
        ([[1, 0], [0, 1]], [1, 0], {"steps": [1]}, "reward 'steps' has shape (1,)"),
    ],
)
def test_invalid_dtmcs_are_rejected_with_clear_messages(matrix, initial, rewards, message):
    with pytest.raises(DTMCError) as info:
        DTMC(sp.csr_array(np.array(matrix, dtype=float)), np.array(initial, float), {}, rewards)
    assert message in str(info.value)
    assert isinstance(info.value, LtlsafeError)


def test_reserved_and_bad_labels_rejected():
    with pytest.raises(DTMCError, match="reserved"):
        DTMC(np.eye(2), [1, 0], {"init": [1, 0]})
    with pytest.raises(DTMCError, match="label 'x' has shape"):
        DTMC(np.eye(2), [1, 0], {"x": [1, 0, 0]})


def test_restrict_reachable_renumbers_and_keeps_values():
    matrix = np.array([[0, 1, 0], [0, 1, 0], [0, 0.5, 0.5]])  # state 2 unreachable from 0
    d = DTMC(matrix, [1, 0, 0], {"done": [0, 1, 0]}, {"r": [3, 0, 7]}, state_keys=["a", "b", "c"])
    r = d.restrict_reachable()
    assert r.n_states == 2
    assert r.state_keys == ["a", "b"]
    assert r.rewards["r"].tolist() == [3, 0]
    assert check(r, ['R=? [F "done"]'], "builtin") == check(d, ['R=? [F "done"]'], "builtin")
    full = chain()
    assert full.restrict_reachable() is full


def test_explicit_files_round_trip(tmp_path):
    d = chain(initial=(0.5, 0.5, 0.0, 0.0))
    files = prism_io.write_prism_explicit(d, tmp_path / "m")
    assert files.tra.read_text().splitlines()[0] == "4 6"
    assert files.lab.read_text().splitlines()[0] == '0="init" 1="done" 2="odd"'
    back = prism_io.read_prism_explicit(files.tra, files.lab, list(files.srew.values()))
    assert back.equals(d)
    assert set(back.rewards) == {"steps", "cost"}


def test_round_trip_is_bit_exact_on_awkward_floats(tmp_path):
    rng = np.random.default_rng(3)
    m = rng.random((6, 6))
    m /= m.sum(axis=1, keepdims=True)
    d = DTMC(m, np.eye(6)[0], {"a": rng.random(6) < 0.5}, {"r": rng.random(6) / 3})
    files = prism_io.write_prism_explicit(d, tmp_path / "x")
    back = prism_io.read_prism_explicit(files.tra, files.lab, files.srew)
    assert back.equals(d, atol=0.0)


def test_prism_files_texts_are_what_is_written(tmp_path):
    d = chain(initial=(0.5, 0.5, 0.0, 0.0))
    files = prism_io.write_prism_explicit(d, tmp_path / "f")
    assert prism_io.tra_text(d) == files.tra.read_text()
    assert prism_io.lab_text(d) == files.lab.read_text()
    back = prism_io.read_prism_explicit(files.tra, files.lab, files.srew)
    assert type(back) is DTMC and back.equals(d)
    prism_io.write_prism_language(d, tmp_path / "f.pm", tmp_path / "f.props", ['P=? [F "done"]'])
    assert (tmp_path / "f.pm").read_text() == prism_io.to_prism_language(d)
    assert (tmp_path / "f.props").read_text() == 'P=? [F "done"]\n'


def test_non_uniform_initial_needs_a_start_state(tmp_path):
    d = chain(initial=(0.25, 0.75, 0, 0))
    with pytest.raises(DTMCError, match="with_start_state"):
        prism_io.write_prism_explicit(d, tmp_path / "m")
    s = d.with_start_state()
    assert s.n_states == 5 and s.initial_states.tolist() == [0]
    props = ['R{"steps"}=? [F "done"]', 'P=? [F "odd"]', 'R{"cost"}=? [F "done"]']
    assert np.allclose(check(s, props, "builtin"), check(d, props, "builtin"), rtol=1e-12)
    prism_io.write_prism_explicit(s, tmp_path / "m")  # now writable


@pytest.mark.parametrize(
    ("tra", "lab", "message"),
    [
        ("2 2\n0 1 1\n1 1 1\n", '0="done"\n1: 0\n', 'no "init" label'),
        ("2 3\n0 1 1\n1 1 1\n", '0="init"\n0: 0\n', "header says 3 transitions"),
        (
            "2 2\n0 1 x\n1 1 1\n",
            '0="init"\n0: 0\n',
            "m.tra:2: expected 'source target probability'",
        ),
        ("2 2\n0 5 1\n1 1 1\n", '0="init"\n0: 0\n', "out of range"),
        ("2 2\n0 1 0.5\n1 1 1\n", '0="init"\n0: 0\n', "row 0 (state 0) sums to 0.5"),
        ("2 2\n0 1 1\n1 1 1\n", '0="init"\n0: 3\n', "label index 3 is not in the header"),
    ],
)
def test_bad_explicit_files_name_the_file_and_line(tmp_path, tra, lab, message):
    (tmp_path / "m.tra").write_text(tra)
    (tmp_path / "m.lab").write_text(lab)
    with pytest.raises(DTMCError) as info:
        prism_io.read_prism_explicit(tmp_path / "m.tra", tmp_path / "m.lab")
    assert message in str(info.value)


def test_missing_file_is_a_clean_error(tmp_path):
    with pytest.raises(DTMCError, match="cannot read"):
        prism_io.read_prism_explicit(tmp_path / "none.tra", tmp_path / "none.lab")


def test_srew_without_header_is_named_from_file_name(tmp_path):
    (tmp_path / "m.tra").write_text("2 2\n0 1 1\n1 1 1\n")
    (tmp_path / "m.lab").write_text('0="init" 1="done" 2="deadlock"\n0: 0\n1: 1\n')
    (tmp_path / "m.battery.srew").write_text("2 1\n0 2.5\n")
    (tmp_path / "plain.srew").write_text("2 1\n0 1\n")
    d = prism_io.read_prism_explicit(
        tmp_path / "m.tra",
        tmp_path / "m.lab",
        [tmp_path / "m.battery.srew", tmp_path / "plain.srew"],
    )
    assert sorted(d.rewards) == ["battery", "reward"]
    assert "deadlock" not in d.labels  # PRISM's own label, recomputed by PRISM
    assert d.rewards["battery"].tolist() == [2.5, 0.0]


def test_prism_language_export_is_readable():
    text = prism_io.to_prism_language(chain())
    assert "dtmc" in text and "s : [0..3] init 0;" in text
    assert "[] s=0 -> 0.25 : (s'=1) + 0.75 : (s'=2);" in text
    assert 'label "done" = s=3;' in text
    assert 'rewards "steps"' in text


def test_import_does_not_load_stormpy():
    import subprocess
    import sys

    code = "import sys, ltlsafe.verify; print('stormpy' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_srew_without_headers_keeps_names_through_file_names(tmp_path):
    d = chain()
    files = prism_io.write_prism_explicit(d, tmp_path / "m", headers=False)
    assert not files.srew["cost"].read_text().startswith("#")
    back = prism_io.read_prism_explicit(files.tra, files.lab, list(files.srew.values()))
    assert back.equals(d)


def test_prism_language_writer_writes_props_file(tmp_path):
    props = ['R{"steps"}=? [ F "done" ]', 'P=? [ G !"odd" ]']
    prism_io.write_prism_language(chain(), tmp_path / "m.pm", tmp_path / "m.props", props)
    assert (tmp_path / "m.props").read_text().splitlines() == props
    assert (tmp_path / "m.pm").read_text().startswith("// Generated by ltlsafe")


def test_all_zero_reward_still_gives_a_valid_rewards_block():
    stormpy = pytest.importorskip("stormpy")
    d = DTMC(np.eye(2), [1, 0], {"done": [0, 1]}, {"zero": [0, 0]})
    text = prism_io.to_prism_language(d)
    assert 'rewards "zero"\n  true : 0;\nendrewards' in text
    import tempfile

    with tempfile.NamedTemporaryFile("w", suffix=".pm", delete=False) as f:
        f.write(text)
    model = stormpy.build_model(stormpy.parse_prism_program(f.name))
    assert "zero" in model.reward_models


def test_trusted_constructor_still_checks_shapes_and_names():
    m = sp.csr_array(np.eye(2))
    d = DTMC._from_trusted_parts(m, np.array([1.0, 0.0]), {"done": np.array([0, 1], bool)}, {})
    assert d.n_states == 2 and d.labels["done"][1]
    with pytest.raises(DTMCError, match="shape"):
        DTMC._from_trusted_parts(m, np.array([1.0, 0.0]), {"x": np.zeros(3, bool)}, {})
    with pytest.raises(DTMCError, match="reserved"):
        DTMC._from_trusted_parts(m, np.array([1.0, 0.0]), {"init": np.zeros(2, bool)}, {})


def test_prism_keywords_are_refused_as_names():
    # PRISM refuses its keywords as label and reward names even quoted (issue 12, defect 7).
    for labels, rewards, word in [({"F": [True]}, {}, "'F'"), ({}, {"max": [1.0]}, "'max'")]:
        with pytest.raises(DTMCError, match=f"{word} is a PRISM keyword"):
            DTMC(np.eye(1), [1.0], labels, rewards)
