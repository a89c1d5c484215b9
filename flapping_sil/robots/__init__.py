"""Each wingbeat-resolved robot's scenario loader: its model, controller design, parameters
and scenarios put together as a flapping_sil.engine.wingbeat_run.WingbeatRun."""
