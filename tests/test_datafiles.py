"""The data-file comparison the regeneration tests use: round-off passes, real changes fail."""

from datafiles import first_difference


def test_round_off_in_the_last_digits_passes():
    a = b'{\n "num": [\n  11945.331098919867\n ],\n "name": "G2"\n}\n'
    b = b'{\n "num": [\n  11945.331098919871\n ],\n "name": "G2"\n}\n'
    assert first_difference(a, b) is None
    assert first_difference(b"t,y\n0.001,1e-17\n", b"t,y\n0.001,3e-17\n") is None


def test_real_changes_are_reported_with_the_line():
    assert "line 3" in first_difference(b"a\nb\n1.0,2.0\n", b"a\nb\n1.0,2.001\n")
    assert "text" in first_difference(b'"model": "second"', b'"model": "third"')
    assert "lines" in first_difference(b"1\n2\n", b"1\n")
    assert first_difference(b"[1.0, 2.0]", b"[1.0, 2.0, 3.0]") is not None
    assert first_difference(b"x=nan", b"x=nan") is None          # identical text
    assert first_difference(b"1e308", b"-1e308") is not None
