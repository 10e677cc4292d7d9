def pytest_configure(config):
    config.addinivalue_line("markers", "slow: uses the high-precision mpmath reference (seconds per case)")
