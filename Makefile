PYTHON ?= python3

.PHONY: derive test check-appendix bench install clean

derive:        ## regenerate generated/ from derive/ and templates/
	$(PYTHON) -m ccdyn_derive

test:          ## the whole test suite (what CI runs)
	$(PYTHON) -m pytest -q

check-appendix:  ## compare the paper's printed Appendix with the derived Q_v
	$(PYTHON) -m ccdyn_gen check-appendix

bench:         ## benchmarks: C from C, C through Python, NumPy, quadrature baseline
	$(PYTHON) -m ccdyn_gen bench

install:
	$(PYTHON) -m pip install -e ".[dev]"

clean:
	rm -rf build dist *.egg-info .pytest_cache out
