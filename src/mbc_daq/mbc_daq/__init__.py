"""mbc_daq: the G-Link accelerometer emulation and the analyzer (bags, residual-vibration RMS)."""
