# Register rig-daq serve as a Task Scheduler task that starts at boot (run as Administrator).
# Not tried by the project (its CI is Linux): read it before running it.
param(
    [string]$Exe = "C:\rig-daq\.venv\Scripts\rig-daq.exe",
    [string]$Config = "C:\rig-daq\etc\rig.toml",
    [string]$Account = "$env:COMPUTERNAME\rigdaq"
)
$action = New-ScheduledTaskAction -Execute $Exe -Argument "serve --config `"$Config`""
$trigger = New-ScheduledTaskTrigger -AtStartup
$settings = New-ScheduledTaskSettingsSet -RestartCount 999 -RestartInterval (New-TimeSpan -Minutes 1) `
    -ExecutionTimeLimit ([TimeSpan]::Zero) -StartWhenAvailable
$password = Read-Host -AsSecureString "Password of $Account"
$plain = [Runtime.InteropServices.Marshal]::PtrToStringAuto([Runtime.InteropServices.Marshal]::SecureStringToBSTR($password))
Register-ScheduledTask -TaskName "rig-daq" -Action $action -Trigger $trigger -Settings $settings `
    -User $Account -Password $plain -RunLevel Limited -Description "rig-daq: brake test rig service"
