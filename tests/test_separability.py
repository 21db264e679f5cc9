"""Separability measures of the recognition diagnosis, against hand-worked values."""

import numpy as np
import pytest

from pbrtex.evaluation.recognition.separability import fisher_ratios, nn_margins, separability_table


def test_margins_hand_worked_1d():
    ref = np.array([[0.0], [10.0]])
    ry = np.array(["a", "b"], dtype=object)
    test = np.array([[1.0], [6.0], [10.5]])
    ty = np.array(["a", "a", "b"], dtype=object)
    # a at 1: other 9, own 1 -> 8; a at 6: other 4, own 6 -> -2; b at 10.5: other 10.5, own 0.5 -> 10
    np.testing.assert_allclose(nn_margins(ref, ry, test, ty), [8.0, -2.0, 10.0])


def test_margin_takes_the_nearest_of_several_references_2d():
    ref = np.array([[0.0, 0.0], [3.0, 4.0], [6.0, 8.0]])
    ry = np.array(["a", "b", "a"], dtype=object)
    # (6, 8) is its own a reference: own 0; nearest b is (3, 4) at 5
    np.testing.assert_allclose(nn_margins(ref, ry, [[6.0, 8.0]], ["a"]), [5.0])


def test_fisher_ratio_hand_worked():
    X = np.array([[0.0], [2.0], [10.0], [12.0], [30.0], [30.0]])
    y = np.array(["a", "a", "b", "b", "c", "c"], dtype=object)
    classes, J = fisher_ratios(X, y)
    assert classes == ["a", "b", "c"]
    # means 1, 11, 30; spreads 1, 1, 0: J(a,b) = 100 / 2, J(a,c) = 841 / 1, J(b,c) = 361 / 1
    np.testing.assert_allclose(J[0, 1], 50.0)
    np.testing.assert_allclose(J[0, 2], 841.0)
    np.testing.assert_allclose(J[1, 2], 361.0)
    np.testing.assert_array_equal(J, J.T)
    assert np.all(np.isinf(np.diag(J)))


def test_table_names_the_most_confusable_texture():
    ref = np.array([[1.0], [11.0], [30.0]])
    ry = np.array(["a", "b", "c"], dtype=object)
    X = np.array([[0.0], [2.0], [10.0], [12.0], [30.0], [30.0]])
    y = np.array(["a", "a", "b", "b", "c", "c"], dtype=object)
    t = separability_table(ref, ry, X, y).set_index("texture")
    assert t.loc["a", "nearest_texture"] == "b" and t.loc["c", "nearest_texture"] == "b"
    assert t.loc["a", "fisher_nearest"] == pytest.approx(50.0)
    # a's tests at 0 and 2: margins 11 - 1 = 10 and 9 - 1 = 8
    assert t.loc["a", "margin_median"] == pytest.approx(9.0)
    assert t.loc["a", "margin_positive"] == 100.0 and (t["n_test"] == 2).all()


def test_bad_input_is_named():
    with pytest.raises(ValueError, match="without references: \\['z'\\]"):
        nn_margins([[0.0], [1.0]], ["a", "b"], [[0.0]], ["z"])
    with pytest.raises(ValueError, match="two classes"):
        nn_margins([[0.0]], ["a"], [[0.0]], ["a"])


def test_one_class_has_no_margin():
    t = separability_table([[0.0]], ["a"], [[1.0], [2.0]], ["a", "a"])
    assert np.isnan(t.loc[0, "margin_median"]) and t.loc[0, "nearest_texture"] == ""


def test_best_below_model_note():
    import pandas as pd

    from pbrtex.evaluation.recognition.runs import CaseResult
    from pbrtex.evaluation.recognition.tables import best_below_model_note

    def case(name, right, selected, err):
        s = pd.DataFrame({"texture_correct": right})
        return CaseResult(name, s, tuple(selected), err, 4, 8, [])

    best = case("best", [True, False, False, True], ["a"], 0.25)        # 50 %
    model = case("model", [True, True, True, False], ["a", "b"], 0.0)   # 75 %
    note = best_below_model_note({"best": best, "model": model})
    assert note.startswith("best < model (50.00 vs 75.00 %)")
    assert "stops at 1 feature(s) with training error 25.00%, the model's at 2 (0.00%)" in note
    assert best_below_model_note({"best": model, "model": best}) is None
    assert best_below_model_note({"model": model}) is None
