"""The MCAP log: what its channels carry (messages), the shared-memory ring the control loop
publishes into (tick_ring), the writer process (writer), streaming reading with CRC checks
(reader), streaming metrics (metrics), the summary table (report), the figures (plots) and
what `acv replay` does with a log on its own (replay)."""
