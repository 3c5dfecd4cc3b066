from hapticli.cli.main import main

main()
