from hydrocli.cli import main

main()
