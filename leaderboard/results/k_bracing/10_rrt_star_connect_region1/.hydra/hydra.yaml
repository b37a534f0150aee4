hydra:
  run:
    dir: outputs/${planner.name}/region${region}/${now:%Y-%m-%d_%H-%M-%S}
  sweep:
    dir: /tmp/newres/k_bracing
    subdir: ${hydra.job.num}_${planner.name}_region${region}
  launcher:
    _target_: hydra_plugins.hydra_joblib_launcher.joblib_launcher.JoblibLauncher
    n_jobs: 2
    backend: null
    prefer: processes
    require: null
    verbose: 0
    timeout: null
    pre_dispatch: 2*n_jobs
    batch_size: auto
    temp_folder: null
    max_nbytes: null
    mmap_mode: r
  sweeper:
    _target_: hydra._internal.core_plugins.basic_sweeper.BasicSweeper
    max_batch_size: null
    params: null
  help:
    app_name: towerbench run
    header: "usage: towerbench run [HYDRA FLAGS] [key=value ...]\nPlan every query\
      \ of a tower region with one planner; results under hydra.run.dir (resumable).\n\
      \  towerbench run planner=bbirrt region=2 runs=50\n  towerbench run -m planner=bbirrt,rrt_star_connect\
      \ region=1,2,3 hydra/launcher=joblib\n  towerbench run --config-dir DIR planner=my\
      \    (DIR/planner/my.yaml: name: <registered planner>, params: {...})\nHydra\
      \ flags (-m, --cfg job, --info, --config-dir, -sc ...) go before the overrides.\n"
    footer: 'Planners: `towerbench planners`; parameters: planner.params.<key>=<value>
      (checked before any trial).

      Use --hydra-help to view Hydra specific help (flags, launchers, shell completion).

      '
    template: '${hydra.help.header}

      == Configuration groups ==

      Compose your configuration from those groups (group=option)


      $APP_CONFIG_GROUPS


      == Config ==

      Override anything in the config (foo.bar=value)


      $CONFIG


      ${hydra.help.footer}

      '
  hydra_help:
    template: 'Hydra (${hydra.runtime.version})

      See https://hydra.cc for more info.


      == Flags ==

      $FLAGS_HELP


      == Configuration groups ==

      Compose your configuration from those groups (For example, append hydra/job_logging=disabled
      to command line)


      $HYDRA_CONFIG_GROUPS


      Use ''--cfg hydra'' to Show the Hydra config.

      '
    hydra_help: ???
  hydra_logging:
    version: 1
    formatters:
      simple:
        format: '[%(asctime)s][HYDRA] %(message)s'
    handlers:
      console:
        class: logging.StreamHandler
        formatter: simple
        stream: ext://sys.stdout
    root:
      level: INFO
      handlers:
      - console
    loggers:
      logging_example:
        level: DEBUG
    disable_existing_loggers: false
  job_logging:
    version: 1
    formatters:
      simple:
        format: '[%(asctime)s][%(name)s][%(levelname)s] - %(message)s'
    handlers:
      console:
        class: logging.StreamHandler
        formatter: simple
        stream: ext://sys.stdout
      file:
        class: logging.FileHandler
        formatter: simple
        filename: ${hydra.runtime.output_dir}/${hydra.job.name}.log
    root:
      level: INFO
      handlers:
      - console
      - file
    disable_existing_loggers: false
  env: {}
  mode: MULTIRUN
  searchpath: []
  callbacks: {}
  output_subdir: .hydra
  overrides:
    hydra:
    - hydra/launcher=joblib
    - hydra.launcher.n_jobs=2
    - hydra.sweep.dir=/tmp/newres/k_bracing
    - hydra.mode=MULTIRUN
    task:
    - planner=rrt_star_connect
    - region=1
    - split=test
    - tower_variant=k_bracing
    - runs=3
    - time_limit=2.0
    - record=False
    - progress=False
  job:
    name: towerbench_run
    chdir: false
    override_dirname: planner=rrt_star_connect,progress=False,record=False,region=1,runs=3,split=test,time_limit=2.0,tower_variant=k_bracing
    id: towerbench_run_10
    num: 10
    config_name: run
    env_set: {}
    env_copy: []
    config:
      override_dirname:
        kv_sep: '='
        item_sep: ','
        exclude_keys: []
  runtime:
    version: 1.3.8
    version_base: '1.3'
    cwd: /tmp/wt_bcdca15
    config_sources:
    - path: hydra.conf
      schema: pkg
      provider: hydra
    - path: towerbench.conf
      schema: pkg
      provider: main
    - path: ''
      schema: structured
      provider: schema
    output_dir: /tmp/newres/k_bracing/10_rrt_star_connect_region1
    choices:
      planner: rrt_star_connect
      hydra/env: default
      hydra/callbacks: null
      hydra/job_logging: default
      hydra/hydra_logging: default
      hydra/hydra_help: default
      hydra/help: towerbench
      hydra/sweeper: basic
      hydra/launcher: joblib
      hydra/output: default
  verbose: false
