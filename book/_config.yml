# The book's configuration (jupyter-book 1.x). humangen.pipeline.book copies book/ into a folder under build/,
# adds the run's numbers and references as MyST substitutions (parse.myst_substitutions), its artefacts and its
# executed notebooks, and builds it with warnings as errors. The notebooks are never executed here.
title: "Generative models of human walking: a reproduction"
author: humangen
copyright: ""
logo: ""
only_build_toc_files: true
exclude_patterns: [_build, Thumbs.db, .DS_Store, "**.ipynb_checkpoints"]

execute:
  execute_notebooks: "off"

parse:
  # no dollarmath: a "$" in a caption must not become maths (MathJax would need the network)
  myst_enable_extensions: [colon_fence, substitution]
  myst_url_schemes: [mailto, http, https]

html:
  use_edit_page_button: false
  use_repository_button: false
  use_issues_button: false
  use_download_button: false
  use_multitoc_numbering: false
  home_page_in_navbar: true
  extra_footer: ""
  comments:
    hypothesis: false
    utterances: false

launch_buttons:
  notebook_interface: classic
  binderhub_url: ""
  jupyterhub_url: ""
  colab_url: ""
  deepnote_url: ""
  thebe: false

repository:
  url: ""

latex:
  use_jupyterbook_latex: false

sphinx:
  config:
    numfig: false  # figures and tables carry the 2020 report's numbers in their captions, from the registry
    html_show_copyright: false
    html_show_sphinx: false
    nb_merge_streams: true
    nb_output_stderr: remove
    suppress_warnings: ["myst.header"]
    html_static_path: ["_static"]
    html_css_files: ["custom.css"]
