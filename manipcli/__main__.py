from manipcli.cli.app import main

main()
