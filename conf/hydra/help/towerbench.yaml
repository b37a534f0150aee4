# `towerbench run --help` (selected in conf/run.yaml: override hydra/help: towerbench)
app_name: towerbench run

header: |
  usage: towerbench run [HYDRA FLAGS] [key=value ...]
  Plan every query of a tower region with one planner; results under hydra.run.dir (resumable).
    towerbench run planner=bbirrt region=2 runs=50
    towerbench run -m planner=bbirrt,rrt_star_connect region=1,2,3 hydra/launcher=joblib
    towerbench run --config-dir DIR planner=my    (DIR/planner/my.yaml: name: <registered planner>, params: {...})
  Hydra flags (-m, --cfg job, --info, --config-dir, -sc ...) go before the overrides.

footer: |
  Planners: `towerbench planners`; parameters: planner.params.<key>=<value> (checked before any trial).
  Use --hydra-help to view Hydra specific help (flags, launchers, shell completion).

template: |
  ${hydra.help.header}
  == Configuration groups ==
  Compose your configuration from those groups (group=option)

  $APP_CONFIG_GROUPS

  == Config ==
  Override anything in the config (foo.bar=value)

  $CONFIG

  ${hydra.help.footer}
