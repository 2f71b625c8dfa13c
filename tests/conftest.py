import pytest

from spikearm.chip.settings import RunSettings


@pytest.fixture
def nominal():
    """The calibrated chip without mismatch."""
    return RunSettings(seed=0, mismatch_cv=0.0)


@pytest.fixture
def one_line_error(capsys):
    """Run the CLI with `argv`; return its error output, after checking it is one line and exit code 2."""
    from spikearm.cli import main

    def run(argv):
        with pytest.raises(SystemExit) as code:
            main(argv)
        assert code.value.code == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1, err
        return err

    return run
